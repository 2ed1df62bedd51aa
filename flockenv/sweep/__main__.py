"""``python -m flockenv.sweep CONFIG`` (same as ``flockenv sweep CONFIG``)."""

from flockenv.sweep.cli import main

raise SystemExit(main())
