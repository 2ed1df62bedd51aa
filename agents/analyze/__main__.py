"""``python -m agents.analyze``: :func:`agents.analyze.main`."""

import sys

from agents.analyze import main

if __name__ == "__main__":
    sys.exit(main())
