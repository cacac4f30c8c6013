#!/usr/bin/env bash
# Set up PAD on a fresh Debian/Ubuntu machine: system libraries, a virtualenv in .venv, the package.
# Idempotent and quiet when everything is already there. Usage: ./setup.sh
set -euo pipefail
cd "$(dirname "$0")"

# open3d needs libusb and libgomp; MuJoCo's off-screen rendering needs EGL (osmesa as fallback).
sys_pkgs=(libusb-1.0-0 libgomp1 libgl1 libegl1 libgl1-mesa-dri libosmesa6)
missing=()
if command -v dpkg-query >/dev/null 2>&1; then
  for p in "${sys_pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
fi
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""
  [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1 && SUDO="sudo"
  echo "setup: installing system libraries: ${missing[*]}" >&2
  $SUDO apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

PY=${PYTHON:-}
if [ -z "$PY" ]; then
  for c in python3.11 python3.12 python3.13 python3; do
    if command -v "$c" >/dev/null 2>&1; then PY=$c; break; fi
  done
fi
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
fi
stamp=.venv/.pad-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ constraints.txt -nt "$stamp" ]; then
  # The versions the project's figures were measured with (results for a seed depend on them).
  cons=()
  if [ "$(.venv/bin/python -c 'import sys; print("%d.%d" % sys.version_info[:2])')" = "3.11" ]; then
    cons=(-c constraints.txt)
  fi
  .venv/bin/python -m pip install -q ${cons[@]+"${cons[@]}"} -e ".[test]"
  # VAL ships its binaries without the run bit on some installs.
  find .venv -path '*val*' -type f \( -name Validate -o -name Parser \) -exec chmod +x {} + 2>/dev/null || true
  touch "$stamp"
fi
# Compile the numba kernels now (~20 s once; a second run only loads numba's cache), so the
# first registration of `pad demo` or of each test worker does not pay for it.
.venv/bin/python -m perception.compiled
