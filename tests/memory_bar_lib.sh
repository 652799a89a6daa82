# Sourced by the tests that hold a build to its --memory, after
# test_lib.sh (fail).
# peak_kb DIR COMMAND...: the command's peak RSS in kB (/usr/bin/time);
# its output goes to DIR/out, and a failure fails the test with it.
peak_kb() {
  local dir=$1
  shift
  /usr/bin/time -f "%M" -o "$dir/rss" "$@" >"$dir/out" 2>&1 || fail "$* failed: $(cat "$dir/out")"
  tail -1 "$dir/rss"
}
# within_bar KB MIB WHAT: the peak at most 1.1 x MIB MiB (the bound --memory
# promises), or the test fails naming WHAT.
within_bar() {
  [ "$1" -le $(($2 * 1024 * 11 / 10)) ] || fail "$3 peaked at $1 kB (bar: 1.1 x $2 MiB)"
}
