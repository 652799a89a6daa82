#!/bin/bash
# serve_upload.sh BUILD_DIR IMAGE... : each IMAGE as the map_Kd of a one-triangle OBJ, zipped
# and uploaded to a svodag-serve of BUILD_DIR (POST /v1/builds?format=zip&depth=5&colour=true);
# prints each job's state and error after at most 90 s of polling (a job still "running" then
# is reported as such; POLL_SECONDS sets it). SVODAG_TEXTURE_CPU_SECONDS, when set, reaches the
# builds; SERVE_OPTIONS are added to svodag-serve's (e.g. "--build-memory 64M").
set -u
build=$1; shift
work=$(mktemp -d /tmp/atex-serve.XXXXXX)
mkdir -p "$work/root" "$work/inputs"
echo tok > "$work/token"
port=$((20000 + RANDOM % 20000))
"$build/apps/svodag-serve" --root "$work/root" --inputs "$work/inputs" --port $port \
  --token-file "$work/token" --build-threads 1 ${SERVE_OPTIONS:-} > "$work/serve.log" 2>&1 &
server=$!
for _ in $(seq 50); do curl -s "http://127.0.0.1:$port/v1/dags" > /dev/null && break; sleep 0.2; done
for image in "$@"; do
  python3 - "$image" "$work/up.zip" <<'PY'
import sys, zipfile
image, out = sys.argv[1], sys.argv[2]
obj = b"mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl t\nf 1/1 2/2 3/3\n"
with zipfile.ZipFile(out, "w") as z:
    z.writestr("m.obj", obj)
    z.writestr("m.mtl", b"newmtl t\nKd 1 1 1\nmap_Kd tex.img\n")
    z.writestr("tex.img", open(image, "rb").read())
PY
  answer=$(curl -s -X POST -H "Authorization: Bearer tok" -H "Content-Type: application/octet-stream" \
    --data-binary "@$work/up.zip" "http://127.0.0.1:$port/v1/builds?format=zip&depth=5&colour=true")
  job=$(sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p' <<< "$answer")
  state=
  for _ in $(seq $((5 * ${POLL_SECONDS:-90}))); do
    body=$(curl -s -H "Authorization: Bearer tok" "http://127.0.0.1:$port/v1/builds/$job")
    state=$(sed -n 's/.*"state":"\([a-z]*\)".*/\1/p' <<< "$body")
    [ "$state" = done ] || [ "$state" = failed ] && break
    sleep 0.2
  done
  printf '%s\t%s\t%s\n' "$(basename "$image")" "$state" "$(sed -n 's/.*"error":"\([^"]*\)".*/\1/p' <<< "$body")"
done
kill -TERM $server; wait $server
rm -rf "$work"
