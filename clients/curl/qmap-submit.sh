#!/bin/sh
# Submits a mesh (OBJ text or Draco bytes: told apart by the file's first
# bytes) and prints the new job's id on stdout.
# Usage: qmap-submit.sh MESH [OPTION=VALUE ...]
#   e.g. qmap-submit.sh bunny.obj target_vertices=5000 feature_angle=40
set -eu
. "$(dirname "$0")/qmap-common.sh"
[ $# -ge 1 ] || die "usage: $0 MESH [OPTION=VALUE ...]"
mesh=$1
shift
[ -f "$mesh" ] || die "no such file: $mesh"
query=""
for kv in "$@"; do
  case $kv in
    *=*) query="$query${query:+&}$kv" ;;
    *) die "options are NAME=VALUE, got '$kv'" ;;
  esac
done
if [ "$(head -c 5 "$mesh")" = "DRACO" ]; then
  type=application/octet-stream
else
  type=text/plain
fi
answer=$(qmap_curl -X POST -H "Content-Type: $type" --data-binary "@$mesh" \
  "$QMAP_URL/v1/jobs${query:+?$query}") || die "submit failed: $answer"
id=$(printf '%s' "$answer" | json_field id)
[ -n "$id" ] || die "no job id in the answer: $answer"
echo "$id"
