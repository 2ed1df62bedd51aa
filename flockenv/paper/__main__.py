"""``python -m flockenv.paper fig3 --scale quick`` (same as ``flockenv reproduce``)."""

from flockenv.paper.reproduce import main

raise SystemExit(main())
