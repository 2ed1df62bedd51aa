"""``python -m baselines.evaluate``: :func:`baselines.evaluate.main`."""

import sys

from baselines.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
