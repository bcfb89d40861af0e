#!/usr/bin/env bash
# The README's run command: installs what is missing, builds, and starts the
# service, qmap-server, in the foreground with its defaults (127.0.0.1:8080,
# one worker per core, data in ./qmap-data, auth off). Stop it with Ctrl-C
# (SIGINT): running jobs go back to the queue and run again at the next start.
#
#   bash server/run.sh                 start the service
#   bash server/run.sh --port 9000 ... extra arguments go to qmap-server
#   bash server/run.sh --demo          instead: run the CLI stages on shipped
#                                      models, results in ./qmap-data/demo/
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${QMAP_BUILD_DIR:-$root/build}"

bash "$root/docker/install-deps.sh"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j"$(nproc)" --target qmap qmap-server

if [ "${1:-}" != "--demo" ]; then
  exec "$build/server/qmap-server" "$@"
fi

qmap="$build/server/qmap"
model="$root/tests/data/stanford-bunny.obj"
out="${QMAP_DATA_DIR:-$PWD/qmap-data}/demo"
mkdir -p "$out"
"$qmap" info "$model"
"$qmap" split "$model" -o "$out/bunny-split.obj"
"$qmap" convert "$out/bunny-split.obj" -o "$out/bunny-split.drc"
"$qmap" metrics "$model" "$out/bunny-split.drc" -o "$out/bunny-split-metrics.json"
cat "$out/bunny-split-metrics.json"
# The base domain of section 3.1.
"$qmap" simplify "$root/tests/data/spot.obj" -o "$out/spot-base.obj" > "$out/spot-base.json"
cat "$out/spot-base.json"
echo "qmap: results in $out (open bunny-split.obj in Blender or MeshLab)" >&2
