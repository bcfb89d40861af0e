#!/bin/sh
# Static checks of docker/Dockerfile and docker/compose.yaml, run by ctest
# (no Docker engine runs on the development and CI machines, and Debian 12
# has no hadolint package, so the image build itself is not run there).
# Usage: docker/check_dockerfile.sh [QMAP_SERVER_BINARY]
# With the built server binary, also checks that every shared library it
# loads comes from a package the runtime stage installs (or their
# dependencies, or the base image), using dpkg and apt-cache when present.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
dockerfile=${QMAP_DOCKERFILE:-$here/Dockerfile}
compose=${QMAP_COMPOSE:-$here/compose.yaml}
binary=${1:-}
failures=0
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

ok() { echo "ok: $*"; }
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }

[ -f "$dockerfile" ] || { echo "FAIL: no $dockerfile"; exit 1; }

# Instructions one per line: comments dropped, continuation lines joined,
# each prefixed with its stage number (1 = first FROM).
awk '
  /^[[:space:]]*#/ { next }
  { sub(/[[:space:]]+$/, "") }
  /\\$/ { sub(/\\$/, ""); buf = buf $0 " "; next }
  { line = buf $0; buf = "" }
  line ~ /^[[:space:]]*$/ { next }
  { sub(/^[[:space:]]+/, "", line)
    if (toupper(line) ~ /^FROM[[:space:]]/) stage++
    print stage "\t" line }
' "$dockerfile" > "$tmp/instructions"

stages=$(grep -ci "^[0-9]*	FROM " "$tmp/instructions" || true)
last=$stages
in_stage() { awk -F '\t' -v s="$1" '$1 == s { print $2 }' "$tmp/instructions"; }
in_stage 1 > "$tmp/build"
in_stage "$last" > "$tmp/runtime"

# Multi-stage, Debian 12 everywhere.
if [ "$stages" -ge 2 ]; then ok "$stages stages"; else fail "not a multi-stage build ($stages FROM)"; fi
bad_base=$(grep -i "^[0-9]*	FROM " "$tmp/instructions" | awk '{print $3}' |
  grep -v -E '^debian:(bookworm|12)([-.:@]|$)' || true)
if [ -z "$bad_base" ]; then ok "every stage is FROM debian:bookworm (Debian 12)"; else fail "base images other than Debian 12: $bad_base"; fi
if grep -qi "^FROM .* AS build\$" "$tmp/build"; then ok "first stage is named build"; else fail "first stage is not 'AS build'"; fi

# The build stage runs the shared install script (the README's and CI's).
if grep -qi '^COPY .*docker/install-deps\.sh' "$tmp/build" && grep -qi '^RUN .*docker/install-deps\.sh' "$tmp/build"; then
  ok "build stage copies and runs docker/install-deps.sh"
else
  fail "build stage does not COPY and RUN docker/install-deps.sh"
fi
if [ -x "$root/docker/install-deps.sh" ] || [ -f "$root/docker/install-deps.sh" ]; then ok "docker/install-deps.sh exists"; else fail "docker/install-deps.sh is missing"; fi
if grep -qi '^RUN .*apt-get install' "$tmp/build"; then fail "build stage installs packages itself: use docker/install-deps.sh"; else ok "build stage installs nothing past the shared script"; fi
if grep -qi '^RUN .*--target qmap-server' "$tmp/build"; then ok "build stage builds the qmap-server target"; else fail "build stage does not build --target qmap-server"; fi
if grep -q 'add_executable(qmap-server' "$root/server/CMakeLists.txt" 2>/dev/null; then
  ok "server/CMakeLists.txt defines qmap-server"
else
  fail "server/CMakeLists.txt has no add_executable(qmap-server"
fi

# The runtime stage: copied binaries, runtime packages only.
if grep -qi '^COPY --from=build ' "$tmp/runtime"; then ok "runtime stage copies from the build stage"; else fail "runtime stage has no COPY --from=build"; fi
if grep -qi '^RUN .*install-deps\.sh' "$tmp/runtime"; then fail "runtime stage runs the build dependencies script"; fi
# Package names the runtime stage installs.
grep -i '^RUN .*apt-get install' "$tmp/runtime" | tr ' ' '\n' |
  sed -n '/install/,$p' | grep -E '^[a-z0-9][a-z0-9.+-]+$' | grep -v -E '^(install|apt-get|rm|&&)$' |
  sort -u > "$tmp/runtime-packages"
dev=$(grep -E -- '-dev$|^(g\+\+|gcc|cmake|make|catch2|pkg-config)' "$tmp/runtime-packages" || true)
if [ -z "$dev" ]; then ok "runtime stage installs no -dev packages or compilers"; else fail "runtime stage installs build packages: $dev"; fi
for p in libdraco7 libembree3-3 libtbb12 libopenmesh1 libsqlite3-0 libcpp-httplib0.11; do
  if grep -qx "$p" "$tmp/runtime-packages"; then ok "runtime installs $p"; else fail "runtime stage does not install $p"; fi
done
if grep -qi '^RUN .*--no-install-recommends' "$tmp/runtime"; then ok "runtime uses --no-install-recommends"; else fail "runtime apt-get install without --no-install-recommends"; fi
if grep -qi '^RUN .*rm -rf /var/lib/apt/lists' "$tmp/runtime"; then ok "runtime removes the apt lists"; else fail "runtime keeps /var/lib/apt/lists"; fi

# Non-root, port, health check, volume, listening address.
user=$(grep -i '^USER ' "$tmp/runtime" | tail -n 1 | awk '{print $2}')
case $user in
  "" ) fail "runtime stage has no USER (it would run as root)" ;;
  root | 0 | root:* | 0:*) fail "runtime stage runs as root ($user)" ;;
  *) ok "runtime runs as non-root user $user" ;;
esac
if grep -qiE '^EXPOSE (.* )?8080( |$|/tcp)' "$tmp/runtime"; then ok "EXPOSE 8080"; else fail "runtime stage has no EXPOSE 8080"; fi
if grep -qiE '^HEALTHCHECK .*CMD.*/healthz' "$tmp/runtime"; then ok "HEALTHCHECK on /healthz"; else fail "no HEALTHCHECK on /healthz"; fi
if grep -qiE '^HEALTHCHECK .*curl' "$tmp/runtime" && ! grep -qx curl "$tmp/runtime-packages"; then
  fail "HEALTHCHECK uses curl but the runtime stage does not install it"
fi
if grep -qi '^VOLUME ' "$tmp/runtime"; then ok "data volume declared"; else fail "no VOLUME for the data dir"; fi
volume=$(grep -i '^VOLUME ' "$tmp/runtime" | tail -n 1 | sed 's/^VOLUME[[:space:]]*//; s/[][",]//g' | awk '{print $1}')
if grep -qiE "^(ENTRYPOINT|CMD) .*--data-dir.*$volume" "$tmp/runtime"; then ok "server data dir is the volume ($volume)"; else fail "the server's --data-dir is not the volume $volume"; fi
if grep -qiE '^(ENTRYPOINT|CMD) .*qmap-server.*--host.*0\.0\.0\.0' "$tmp/runtime"; then ok "server listens on 0.0.0.0 in the container"; else fail "server started without --host 0.0.0.0 (it binds 127.0.0.1 by default)"; fi
if grep -qiE '^ENTRYPOINT \[' "$tmp/runtime"; then ok "exec-form ENTRYPOINT (qmap-server is PID 1 and gets SIGTERM)"; else fail "ENTRYPOINT is not in exec form: SIGTERM would not reach the server"; fi

# compose.yaml: the service, its port and a named volume.
if [ -f "$compose" ]; then
  if grep -q 'dockerfile: docker/Dockerfile' "$compose"; then ok "compose builds docker/Dockerfile"; else fail "compose.yaml does not build docker/Dockerfile"; fi
  if grep -qE '^[[:space:]]*-[[:space:]]*"?[0-9.:]*8080:8080' "$compose"; then ok "compose publishes 8080"; else fail "compose.yaml does not publish 8080"; fi
  named=$(grep -E '^[[:space:]]*-[[:space:]]*[a-zA-Z][a-zA-Z0-9_-]*:/var/lib/qmap' "$compose" | sed 's/^[[:space:]]*-[[:space:]]*//; s/:.*//' | head -n 1)
  if [ -n "$named" ] && awk '/^volumes:/{v=1; next} v && /^[^[:space:]]/{v=0} v' "$compose" | grep -q "^[[:space:]]*$named:"; then
    ok "compose keeps the data in the named volume $named"
  else
    fail "compose.yaml has no named volume on /var/lib/qmap"
  fi
  py=/usr/bin/python3  # Debian's, where python3-yaml installs
  [ -x "$py" ] || py=python3
  if command -v "$py" >/dev/null && "$py" -c 'import yaml' 2>/dev/null; then
    if "$py" - "$compose" <<'PY'
import sys, yaml
doc = yaml.safe_load(open(sys.argv[1]))
svc = doc["services"]["qmap"]
assert svc["build"]["dockerfile"] == "docker/Dockerfile"
assert any(str(v).endswith(":/var/lib/qmap") for v in svc["volumes"])
assert "qmap-data" in doc["volumes"]
PY
    then ok "compose.yaml parses as YAML with the expected service"; else fail "compose.yaml does not parse or lacks the service"; fi
  fi
else
  fail "no $compose"
fi

# Runtime libraries of the real binary vs the runtime packages.
if [ -n "$binary" ] && [ -x "$binary" ] && command -v ldd >/dev/null && command -v dpkg >/dev/null &&
  command -v apt-cache >/dev/null && apt-cache show libdraco7 >/dev/null 2>&1; then
  # Packages in debian:bookworm-slim that the runtime stage can rely on.
  printf '%s\n' libc6 libgcc-s1 libstdc++6 zlib1g gcc-12-base > "$tmp/available"
  # shellcheck disable=SC2046
  apt-cache depends --recurse --no-recommends --no-suggests --no-conflicts --no-breaks \
    --no-replaces --no-enhances $(cat "$tmp/runtime-packages") 2>/dev/null |
    grep -v '^ ' | sed 's/:.*//' >> "$tmp/available"
  sort -u -o "$tmp/available" "$tmp/available"
  # "libname dir" for each library, e.g. "libm.so.6 x86_64-linux-gnu".
  ldd "$binary" | awk '$3 ~ /^\// {n = split($3, p, "/"); print p[n], p[n - 1]}' | sort -u > "$tmp/libs"
  # The files of the available packages, from dpkg's lists (fast; dpkg -S
  # over the whole database only for the libraries not found there).
  while read -r p; do
    for f in "/var/lib/dpkg/info/$p.list" /var/lib/dpkg/info/"$p":*.list; do
      [ -f "$f" ] && cat "$f"
    done
  done < "$tmp/available" > "$tmp/available-files"
  missing=""
  while read -r lib dir; do
    if awk -v want="/$dir/$lib" 'substr($0, length($0) - length(want) + 1) == want { found = 1; exit }
                                 END { exit !found }' "$tmp/available-files"; then
      continue
    fi
    pkg=$(dpkg -S "$lib" 2>/dev/null | awk -v want="/$dir/$lib" '{
        i = index($0, ": "); path = substr($0, i + 2)
        if (substr(path, length(path) - length(want) + 1) == want) { print substr($0, 1, i - 1); exit }
      }' | cut -d: -f1 | cut -d, -f1)
    missing="$missing $lib(${pkg:-no-package})"
  done < "$tmp/libs"
  if [ -z "$missing" ]; then
    ok "every library $(basename "$binary") loads comes from the runtime packages"
  else
    fail "libraries of $(basename "$binary") not in the runtime stage:$missing"
  fi
elif [ -n "$binary" ]; then
  echo "note: library check skipped (no binary at '$binary', or no ldd/dpkg/apt-cache lists)"
fi

echo "note: static checks only; the image build has not been run here (no Docker engine)"
if [ "$failures" -ne 0 ]; then
  echo "$failures check(s) failed"
  exit 1
fi
echo "all Dockerfile checks passed"
