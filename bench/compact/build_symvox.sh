#!/usr/bin/env bash
# Builds SymVox's svbuilder (v0.1, the first commit of
# RvanderLaan/SVDAG-Compression, GPL v3) outside the repo, for run.sh:
#   bench/compact/build_symvox.sh CHECKOUT   (a checkout of commit a74a219)
# It needs CRS4's SpaceLand library, which is not public; the builder uses a
# few of its vector, box, clock and formatting types, which symvox-sl/
# stands in for. Writes CHECKOUT/bin/svbuilder.
set -euo pipefail
checkout=$(cd "$1" && pwd)
standin=$(cd "$(dirname "$0")/symvox-sl" && pwd)
[ "$(git -C "$checkout" rev-parse HEAD)" = a74a219d554b06770d81539a1a9e9b7aeff92868 ] ||
  echo "build_symvox.sh: warning: $checkout is not at SymVox v0.1 (a74a219)" >&2
mkdir -p "$checkout/bin"
cd "$checkout/src"
g++ -O2 -fopenmp -std=c++17 -w -include cmath -I. -I"$standin" svbuilder/main.cpp symvox/*.cpp -o "$checkout/bin/svbuilder"
echo "$checkout/bin/svbuilder"
