#!/usr/bin/env bash
# Installs the Debian 12 packages qmap needs to build, test and run, when they
# are missing. Shared by the README's commands, CI and (later) the Dockerfile.
# Usage: docker/install-deps.sh            (build + test packages)
set -euo pipefail

packages=(
  cmake g++ make pkg-config
  nlohmann-json3-dev libsqlite3-dev
  libdraco-dev draco
  libembree-dev libtbb-dev
  libopenmesh-dev
  catch2
  libcpp-httplib-dev
  python3 python3-jsonschema python3-yaml
  curl
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

echo "qmap: installing missing packages: ${missing[*]}" >&2
sudo=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "qmap: need root (or sudo) to install: ${missing[*]}" >&2; exit 1; }
  sudo="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
