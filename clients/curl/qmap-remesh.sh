#!/bin/sh
# The whole round trip: submit, wait, download the remesh and its metrics.
# Usage: qmap-remesh.sh MESH OUT.obj|OUT.drc [OPTION=VALUE ...]
#   writes OUT and OUT's name with .metrics.json
set -eu
here=$(dirname "$0")
. "$here/qmap-common.sh"
[ $# -ge 2 ] || die "usage: $0 MESH OUT.obj|OUT.drc [OPTION=VALUE ...]"
mesh=$1 out=$2
shift 2
case $out in
  *.drc) format=drc ;;
  *) format=obj ;;
esac
id=$("$here/qmap-submit.sh" "$mesh" "$@")
echo "qmap: job $id" >&2
"$here/qmap-wait.sh" "$id" >/dev/null || die "job $id did not succeed: $(qmap_curl "$QMAP_URL/v1/jobs/$id")"
"$here/qmap-download.sh" "$id" result "$out" "$format"
"$here/qmap-download.sh" "$id" metrics "${out%.*}.metrics.json"
