"""``python -m flockenv`` is the ``flockenv`` command."""

from flockenv.cli import main

raise SystemExit(main())
