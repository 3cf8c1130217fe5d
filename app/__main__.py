"""``python -m app``: the window on the simulated rig (see :func:`app.launch.main`)."""

import sys

from app.launch import main

sys.exit(main())
