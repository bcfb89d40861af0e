# Shared by the qmap curl scripts (POSIX sh; source it, do not run it).
# QMAP_URL      server base URL (default http://127.0.0.1:8080)
# QMAP_API_KEY  API key, sent as "Authorization: Bearer KEY" when set
QMAP_URL=${QMAP_URL:-http://127.0.0.1:8080}
QMAP_URL=${QMAP_URL%/}

# qmap_curl ARGS...: curl with the API key, quiet but showing errors; exits
# non-zero on HTTP errors while still printing the server's JSON error body.
qmap_curl() {
  if [ -n "${QMAP_API_KEY:-}" ]; then
    curl -sS --fail-with-body -H "Authorization: Bearer $QMAP_API_KEY" "$@"
  else
    curl -sS --fail-with-body "$@"
  fi
}

# json_field NAME: the first string or number value of "NAME" in the JSON on
# stdin (good enough for the flat fields of a job record; use jq for more).
json_field() {
  { tr -d '\n'; echo; } | sed -n "s/.*\"$1\"[[:space:]]*:[[:space:]]*\"\{0,1\}\([^\",}]*\).*/\1/p" | head -n 1
}

die() {
  echo "qmap: $*" >&2
  exit 1
}
