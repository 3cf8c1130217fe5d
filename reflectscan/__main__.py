"""``python -m reflectscan``: the command line (:func:`reflectscan.cli.main`)."""

from reflectscan.cli import main

raise SystemExit(main())
