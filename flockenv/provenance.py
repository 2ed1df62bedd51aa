"""Where a result came from: the package version and the git commit of the checkout.

Base layer (standard library only), so the engine's outputs, the env's snapshot cache
keys and the scripts' run records all describe the code the same way.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

#: The package version (also ``flockenv.__version__``).
__version__ = "0.1.0"


def code_version() -> dict[str, str]:
    """Package version and, when run from a git checkout, the commit (``+dirty`` if modified).

    Returns:
        ``{"flockenv": "0.1.0", "git": "<sha>[+dirty]"}``; ``git`` is missing outside a
        checkout or without git.
    """
    out = {"flockenv": __version__}
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        if sha.returncode == 0:
            dirty = subprocess.run(
                ["git", "status", "--porcelain", "--untracked-files=no"],
                cwd=here,
                capture_output=True,
                text=True,
                timeout=5,
            )
            out["git"] = sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def code_id() -> str:
    """One string for the code: the git commit (``+dirty`` if modified), else the version."""
    v = code_version()
    return v.get("git", v["flockenv"])


__all__ = ["__version__", "code_id", "code_version"]
