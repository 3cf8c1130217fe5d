"""``python -m app``: the window on the simulated rig (see :func:`app.main.main`)."""

import sys

from app.main import main

sys.exit(main())
