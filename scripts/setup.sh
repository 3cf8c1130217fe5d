#!/usr/bin/env bash
# Install what ReflectScan needs on a Debian machine (run as root), idempotently:
#  1. the Debian libraries Qt, VTK (EGL/llvmpipe) and a virtual X server need,
#  2. a virtual environment in .venv with the package and its dependencies.
# Fast when everything is already there (dpkg -s and a stamp of pyproject.toml).
set -euo pipefail
cd "$(dirname "$0")/.."

# Qt offscreen + VTK through EGL/Mesa llvmpipe:
DEB_RENDER="libgl1 libegl1 libxkbcommon0 libfontconfig1 libdbus-1-3 libglib2.0-0"
# real windows on a virtual X server (Qt's xcb platform plugin):
DEB_X="xvfb xauth libxkbcommon-x11-0 libxcb-cursor0 libxcb-icccm4 libxcb-keysyms1 libxcb-shape0"

missing=()
for p in $DEB_RENDER $DEB_X; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}" >&2
  if [ "$(id -u)" != 0 ]; then
    echo "setup: need root to install ${missing[*]} (run: sudo apt-get install ${missing[*]})" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >&2
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv" >&2
  "$PY" -m venv .venv
fi
stamp=.venv/.reflectscan-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing Python packages into .venv" >&2
  .venv/bin/python -m pip install -q --upgrade pip >&2
  .venv/bin/python -m pip install -q -e '.[test]' >&2
  echo "$want" > "$stamp"
fi
