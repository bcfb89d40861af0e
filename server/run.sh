#!/usr/bin/env bash
# The README's run command. Until the HTTP server lands (issue 6) this builds
# everything and runs the pipeline stages that exist on a model shipped in the
# repository, writing the results to ./qmap-data/demo/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${QMAP_BUILD_DIR:-$root/build}"

bash "$root/docker/install-deps.sh"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j"$(nproc)" --target qmap

qmap="$build/server/qmap"
model="$root/tests/data/stanford-bunny.obj"
out="${QMAP_DATA_DIR:-$PWD/qmap-data}/demo"
mkdir -p "$out"
"$qmap" info "$model"
"$qmap" split "$model" -o "$out/bunny-split.obj"
"$qmap" convert "$out/bunny-split.obj" -o "$out/bunny-split.drc"
"$qmap" metrics "$model" "$out/bunny-split.drc" -o "$out/bunny-split-metrics.json"
cat "$out/bunny-split-metrics.json"
# The base domain of section 3.1 (simplification is in progress: issue 3).
"$qmap" simplify "$root/tests/data/spot.obj" -o "$out/spot-base.obj" > "$out/spot-base.json"
cat "$out/spot-base.json"
echo "qmap: results in $out (open bunny-split.obj in Blender or MeshLab)" >&2
