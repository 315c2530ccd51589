"""`python -m beliefsim` is the `beliefsim` command."""

from beliefsim.cli import main

raise SystemExit(main())
