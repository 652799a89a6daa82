# Sourced by the svodag-serve tests (the caller defines `fail`).
# wait_gone PATH...: until none of the paths exists. A job's end is recorded
# before its work directory and upload are removed (service/README.md), so a
# client can see "cancelled" or "failed" a moment before they go; the bound
# only turns a leak into a message.
wait_gone() {
  for _ in $(seq 3000); do
    local left=
    for p in "$@"; do [ -e "$p" ] && left=$p; done
    [ -z "$left" ] && return 0
    sleep 0.1
  done
  fail "$left was never removed"
}
