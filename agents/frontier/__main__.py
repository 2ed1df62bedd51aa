"""``python -m agents.frontier``: :func:`agents.frontier.main`."""

import sys

from agents.frontier import main

if __name__ == "__main__":
    sys.exit(main())
