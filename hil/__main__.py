"""``python -m hil``: the rig's command line (see :mod:`hil.cli`)."""

from hil.cli import main

raise SystemExit(main())
