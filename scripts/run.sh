#!/usr/bin/env bash
# `make run`: start ReflectScan on its embedded default, the simulated rig
# with a sample object.
#  - With a display ($DISPLAY) and the window built (app/main.py): the window.
#  - Otherwise: the headless pipeline, as far as its commands exist
#    (simulate -> info -> select -> estimate), into out/demo.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=.venv/bin/python
RS=.venv/bin/reflectscan
# (the two variables let the test suite run the same script small and elsewhere)
OUT=${REFLECTSCAN_DEMO_OUT:-out/demo}
SIZE=${REFLECTSCAN_DEMO_SIZE:-256x128}

if [ -n "${DISPLAY:-}" ] && [ -f app/main.py ]; then
  exec "$PY" -m app "$@"
fi

# `reflectscan NAME --help` exits 0 for a command that exists, 2 otherwise.
has() { "$RS" "$1" --help >/dev/null 2>&1; }

if [ -f app/main.py ]; then
  echo "run: no display (\$DISPLAY is empty): running the headless pipeline instead of the window" >&2
fi
if ! has simulate; then
  echo "run: the 'simulate' command is not built yet, so there is no demo session to make." >&2
  echo "run: commands available now:" >&2
  "$RS" --help >&2
  exit 0
fi

echo "run: reflectscan simulate duck --out $OUT --size $SIZE --lights 0,5,27,33" >&2
"$RS" simulate duck --out "$OUT" --size "$SIZE" --lights 0,5,27,33
echo "run: reflectscan info $OUT" >&2
"$RS" info "$OUT"
for step in estimate select; do
  if has "$step"; then
    echo "run: reflectscan $step $OUT" >&2
    "$RS" "$step" "$OUT"
  else
    echo "run: the '$step' command is not built yet; stopping after the steps above" >&2
    break
  fi
done
echo "run: the session and its results are in $OUT/: $(cd "$OUT" && ls -m)"
