"""``python -m agents.train``: :func:`agents.train.main`."""

import sys

from agents.train import main

if __name__ == "__main__":
    sys.exit(main())
