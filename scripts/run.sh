#!/usr/bin/env bash
# `make run`: start ReflectScan on its embedded default, the simulated rig
# with a sample object.
#  - With a display ($DISPLAY) and the window built (app/main.py): the window.
#  - Otherwise: the headless pipeline, as far as its commands exist
#    (simulate the range scan, select lights, capture them, estimate,
#    relight, export), into out/demo.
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

run() { echo "run: reflectscan $*" >&2; "$RS" "$@"; }

# the demo's folder is replaced on every run (simulate deletes only a simulated session, and refuses to
# start beside what the last run's steps made from it: they are cleared here, in the demo's own folder)
if [ -f "$OUT/session.json" ] && grep -q '"simulation"' "$OUT/session.json"; then
  rm -rf "$OUT/results" "$OUT/selection" "$OUT/selection.json"
fi
# range scan and ground truth, then the light selection from the range alone,
# then one texture revolution per selected light on the simulated rig
run simulate duck --out "$OUT" --size "$SIZE" --lights none --replace
run select "$OUT"
run scan --scanner sim:duck --mover sim --size "$SIZE" --out "$OUT" --resume --lights auto
run info "$OUT"
if has estimate; then
  run estimate "$OUT"
  if has render; then
    run render "$OUT" --light 0,0,200 --view front --out "$OUT/relit_front.png" --replace
  fi
  if has export; then
    run export "$OUT" --format glb --out "$OUT/export/duck.glb" --replace
    run export "$OUT" --format obj --out "$OUT/export/duck.obj" --replace
  fi
else
  echo "run: the 'estimate' command is not built yet; stopping after the steps above" >&2
fi
echo "run: the session and its results are in $OUT/: $(cd "$OUT" && ls -m)"
