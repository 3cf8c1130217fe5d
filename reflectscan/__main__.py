"""``python -m reflectscan``: the command line (:func:`reflectscan.cli.entry`)."""

from reflectscan.cli import entry

raise SystemExit(entry())
