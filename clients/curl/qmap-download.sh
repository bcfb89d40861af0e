#!/bin/sh
# Downloads what a finished job made.
# Usage: qmap-download.sh JOB_ID result|base|metrics OUT [obj|drc]
#   result: the remesh with UVs (OBJ, or Draco with drc); base: the base
#   domain (OBJ); metrics: the metrics JSON. 409 while the job runs.
set -eu
. "$(dirname "$0")/qmap-common.sh"
[ $# -ge 3 ] || die "usage: $0 JOB_ID result|base|metrics OUT [obj|drc]"
id=$1 what=$2 out=$3 format=${4:-obj}
case $what in
  result) path="result?format=$format" ;;
  base | metrics) path=$what ;;
  *) die "what to download: result, base or metrics, not '$what'" ;;
esac
tmp="$out.part.$$"
if ! qmap_curl -o "$tmp" "$QMAP_URL/v1/jobs/$id/$path"; then
  cat "$tmp" >&2 2>/dev/null || true
  echo >&2
  rm -f "$tmp"
  die "download of $what failed"
fi
mv "$tmp" "$out"
echo "qmap: wrote $out" >&2
