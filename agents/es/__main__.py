"""``python -m agents.es CONFIG [key=value ...]``."""

import sys

from agents.es import main

if __name__ == "__main__":
    sys.exit(main())
