#!/usr/bin/env bash
# Install the reference renderer (Mitsuba 3, tooling only: never a dependency of the
# product or of the test suite) into this worktree's .venv, idempotently:
#  1. pip mitsuba==3.9.1 drjit==1.5.0 (the optional extra `reference` of pyproject.toml),
#  2. Debian's libllvm19, unpacked (not installed) under .cache/libllvm19: Dr.Jit's
#     CPU backend needs libLLVM at run time and the system's LLVM 14/15 crash
#     ("Cannot select: fminimum").
# Prints the line to export: DRJIT_LIBLLVM_PATH=...   (scripts/render_reference.py
# sets it itself when it is unset and the library is where this script puts it).
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -x .venv/bin/python ]; then
  echo "mitsuba_setup: no .venv here: run 'make setup' first" >&2
  exit 2
fi
if ! .venv/bin/python -c 'import mitsuba, drjit; assert mitsuba.__version__ == "3.9.1" and drjit.__version__ == "1.5.0"' 2>/dev/null; then
  echo "mitsuba_setup: pip install mitsuba==3.9.1 drjit==1.5.0 into .venv" >&2
  .venv/bin/python -m pip install -q "mitsuba==3.9.1" "drjit==1.5.0" >&2
fi

DEST=.cache/libllvm19
LIB=$(ls "$DEST"/usr/lib/*/libLLVM.so.19* 2>/dev/null | head -n 1 || true)
if [ -z "$LIB" ]; then
  mkdir -p "$DEST/deb"
  if ! ls "$DEST"/deb/libllvm19_*.deb >/dev/null 2>&1; then
    echo "mitsuba_setup: apt-get download libllvm19" >&2
    (cd "$DEST/deb" && apt-get download libllvm19 >&2) || {
      echo "mitsuba_setup: 'apt-get download libllvm19' failed (run 'apt-get update' first?)" >&2
      exit 2
    }
  fi
  dpkg -x "$(ls "$DEST"/deb/libllvm19_*.deb | head -n 1)" "$DEST"
  LIB=$(ls "$DEST"/usr/lib/*/libLLVM.so.19* | head -n 1)
fi
LIB=$(readlink -f "$LIB")
# check that the CPU backend really starts with it
DRJIT_LIBLLVM_PATH="$LIB" .venv/bin/python -c '
import drjit as dr, mitsuba as mi
mi.set_variant("llvm_ad_rgb")
assert dr.allclose(dr.sum(mi.Float([1.0, 2.0]) * 2.0), 6.0)
' >&2 || { echo "mitsuba_setup: mitsuba's llvm_ad_rgb variant does not start with $LIB" >&2; exit 2; }
echo "DRJIT_LIBLLVM_PATH=$LIB"
