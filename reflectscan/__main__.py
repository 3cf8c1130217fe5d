from reflectscan.cli import main

raise SystemExit(main())
