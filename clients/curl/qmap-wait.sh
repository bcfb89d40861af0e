#!/bin/sh
# Polls a job until it ends; prints its stage and progress on stderr and the
# final job record on stdout. Exit 0 if it succeeded, 1 if it failed or was
# cancelled (or the server refused the request).
# Usage: qmap-wait.sh JOB_ID     (QMAP_POLL_SECONDS: poll interval, default 1)
set -eu
. "$(dirname "$0")/qmap-common.sh"
[ $# -eq 1 ] || die "usage: $0 JOB_ID"
id=$1
last=""
while :; do
  job=$(qmap_curl "$QMAP_URL/v1/jobs/$id") || die "status failed: $job"
  status=$(printf '%s' "$job" | json_field status)
  stage=$(printf '%s' "$job" | json_field stage)
  progress=$(printf '%s' "$job" | json_field progress)
  if [ "$status $stage" != "$last" ]; then
    pct=$(echo "${progress:-0}" | awk '{ printf "%d%%", $1 * 100 }')
    echo "qmap: $id: $status${stage:+ ($stage)} $pct" >&2
    last="$status $stage"
  fi
  case $status in
    succeeded) echo "$job"; exit 0 ;;
    failed | cancelled) echo "$job"; exit 1 ;;
    queued | running) sleep "${QMAP_POLL_SECONDS:-1}" ;;
    *) die "unexpected answer: $job" ;;
  esac
done
