"""``python -m agents.search``: :func:`agents.search.main`."""

import sys

from agents.search import main

if __name__ == "__main__":
    sys.exit(main())
