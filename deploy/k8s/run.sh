#!/usr/bin/env bash
# The three steps in order (Kubernetes has no dependencies between Jobs):
#   deploy/k8s/run.sh   (kubectl pointed at the cluster; storage.yaml applied)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
kubectl apply -f "$here/plan-job.yaml"
kubectl wait --for=condition=complete --timeout=24h job/svodag-plan
kubectl apply -f "$here/tile-job.yaml"
kubectl wait --for=condition=complete --timeout=72h job/svodag-tiles
kubectl apply -f "$here/merge-job.yaml"
kubectl wait --for=condition=complete --timeout=24h job/svodag-merge
