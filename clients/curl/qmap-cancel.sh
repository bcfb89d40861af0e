#!/bin/sh
# Cancels a queued or running job (a running one stops within about a
# second), or deletes a finished job and its files.
# Usage: qmap-cancel.sh JOB_ID
set -eu
. "$(dirname "$0")/qmap-common.sh"
[ $# -eq 1 ] || die "usage: $0 JOB_ID"
answer=$(qmap_curl -X DELETE "$QMAP_URL/v1/jobs/$1") || die "cancel failed: $answer"
[ -n "$answer" ] && echo "$answer"
exit 0
