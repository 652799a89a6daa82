#!/usr/bin/env bash
# Dependencies point one way (docs/architecture.md): a folder's code and its
# tests include nothing from a folder above it. core < formats < pipeline,
# render (siblings: neither includes the other) < service < apps.
#   tests/layering_test.sh SOURCE_DIR
set -uo pipefail
top=${1:?usage: layering_test.sh SOURCE_DIR}
declare -A allowed=(
  [core]="core"
  [formats]="core formats"
  [pipeline]="core formats pipeline"
  [render]="core formats render"
  [service]="core formats render service"
)
# Tests that build a mesh through the whole pipeline on purpose, to check a
# reader, an import or a compact encoding end to end.
declare -A throughThePipeline=([formats/mesh/polygon_test.cpp]=1 [formats/vdb_test.cpp]=1
  [formats/compact_test.cpp]=1 [render/compact_trace_test.cpp]=1 [render/colour_render_test.cpp]=1)  # real meshes, voxelized by buildInMemory
status=0
for folder in "${!allowed[@]}"; do
  while IFS= read -r line; do
    file=${line%%:*}
    included=$(sed -E 's|.*#include "([a-z_]+)/.*|\1|' <<<"$line")
    [ "$included" = pipeline ] && [ -n "${throughThePipeline[$file]:-}" ] && continue
    case " ${allowed[$folder]} tests " in
      *" $included "*) ;;
      *) echo "layering: $line: $folder/ includes $included/, which is not below it"; status=1 ;;
    esac
  done < <(cd "$top" && grep -rnE '^#include "[a-z_]+/' "$folder" --include='*.cpp' --include='*.h')
done
exit $status
