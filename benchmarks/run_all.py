"""Run every benchmark in one process-free sequence: ``python benchmarks/run_all.py [--full]``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    extra = [a for a in sys.argv[1:] if a in ("--full", "--quick")]
    rc = 0
    for script in sorted(HERE.glob("bench_*.py")):
        print(f"\n## {script.name}\n", flush=True)
        rc |= subprocess.call([sys.executable, str(script), *extra])
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
