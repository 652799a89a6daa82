#!/usr/bin/env bash
# The deployment files, checked with what this machine has: the Kubernetes
# manifests against the API schemas (kubernetes-validate, strict), the
# Dockerfile with hadolint, the systemd unit with systemd-analyze verify, the
# shell scripts with bash -n (and shellcheck when there). What cannot be
# checked here is said, not passed over: no Docker engine runs here, so the
# image is not built, and no Kubernetes API server, so nothing is applied.
#   tests/deploy_test.sh SVODAG_SERVE
set -euo pipefail
serve=$(readlink -f "$1")
source "$(dirname "$0")/test_lib.sh"
tools=$top/.tools/bin
checked=0
unchecked=()

if [ -x "$tools/kubernetes-validate" ]; then
  "$tools/kubernetes-validate" --strict --quiet -k 1.29.0 "$top"/deploy/k8s/*.yaml || fail "Kubernetes manifests"
  # The Indexed Job's shard count matches its completions.
  n=$(sed -n 's/^  completions: \([0-9]*\)/\1/p' "$top/deploy/k8s/tile-job.yaml")
  grep -q -- "--shard \${JOB_COMPLETION_INDEX}/$n " "$top/deploy/k8s/tile-job.yaml" || fail "tile-job: --shard N is not completions ($n)"
  checked=$((checked + 1))
else
  unchecked+=("Kubernetes manifests (no kubernetes-validate: bash deploy/install-deps.sh installs it from PyPI)")
fi

if [ -x "$tools/hadolint" ]; then
  "$tools/hadolint" "$top/deploy/docker/Dockerfile" || fail "Dockerfile"
  checked=$((checked + 1))
else
  unchecked+=("Dockerfile lint (no hadolint)")
fi
unchecked+=("docker build (no Docker engine here)")

if command -v systemd-analyze >/dev/null; then
  # The unit as installed, but with the binary built here and a user that
  # exists (verify checks both).
  unit=$work/svodag-serve.service
  sed "s|/usr/local/bin/svodag-serve|$serve|; s|^User=svodag|User=root|; s|^Group=svodag|Group=root|" \
    "$top/deploy/systemd/svodag-serve.service" >"$unit"
  systemd-analyze verify "$unit" || fail "systemd unit"
  for d in "User=svodag" "ProtectSystem=strict" "ReadWritePaths=" "NoNewPrivileges=yes" "CapabilityBoundingSet="; do
    grep -q "^$d" "$top/deploy/systemd/svodag-serve.service" || fail "the unit lacks $d"
  done
  checked=$((checked + 1))
else
  unchecked+=("systemd unit (no systemd-analyze)")
fi

for s in "$top"/deploy/*.sh "$top"/deploy/slurm/*.sh "$top"/deploy/k8s/*.sh; do
  bash -n "$s" || fail "$s: syntax"
done
if command -v shellcheck >/dev/null; then
  shellcheck -S error "$top"/deploy/*.sh "$top"/deploy/slurm/*.sh "$top"/deploy/k8s/*.sh || fail "shellcheck"
fi
checked=$((checked + 1))

for u in "${unchecked[@]}"; do echo "deploy_test: not checked: $u"; done
echo "deploy_test: ok ($checked checks)"
