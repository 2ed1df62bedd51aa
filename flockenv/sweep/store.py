"""The result store of a sweep: one self-describing file per run plus an append-only index.

Layout of a store directory::

    results/<run_id>.npz        the flockenv.simulate output (meta holds both configs)
    results/<run_id>.ckpt.npz   checkpoint of an unfinished run (removed when it finishes)
    logs/<run_id>.log           per-run log (start, end, wall time, summary or traceback)
    index.jsonl                 one JSON line per finished run

Why it is kill-safe: a result file appears atomically (``simulate`` writes a temporary
file and ``os.replace`` it into place), and only the sweep driver (a single process) appends to
the index, *after* the result exists, with one ``write`` of a whole line followed by
``fsync``. So a ``kill -9`` at any moment leaves either (i) no result (the run resumes
from its checkpoint next time), (ii) a result without an index line (the next sweep finds
it, ``simulate`` returns it without recomputing, and the line is appended), or (iii) a
truncated last line, which :meth:`Store.entries` ignores. Reading deduplicates by
``run_id`` (first complete line wins) and the driver never appends a run that is already
indexed, so no run is ever recorded twice. :meth:`Store.rebuild_index` rewrites the index
atomically from the result files alone.

Code identity: every result file and index line records the code key of what computed
it (:func:`flockenv.provenance.code_key` ``("simulate")``). An entry computed by other
code (another engine version, or a line from before entries recorded it) is *stale*:
:meth:`Store.entries` and :meth:`Store.is_finished` do not see it, so a sweep reruns the
point (``simulate`` then recomputes and replaces its result file) and appends a current
line; the stale line stays in the file as history (:meth:`Store.stale_entries`).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from flockenv.io import write_atomic
from flockenv.provenance import code_key
from flockenv.simulate import checkpoint_path, read_meta

INDEX_NAME = "index.jsonl"


class Store:
    """A sweep's result directory.

    Args:
        root: directory (created on first write).
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    @property
    def index_path(self) -> Path:
        """``<root>/index.jsonl``."""
        return self.root / INDEX_NAME

    def result_path(self, run_id: str) -> Path:
        """Result file of a run."""
        return self.root / "results" / f"{run_id}.npz"

    def log_path(self, run_id: str) -> Path:
        """Log file of a run."""
        return self.root / "logs" / f"{run_id}.log"

    def has_checkpoint(self, run_id: str) -> bool:
        """Whether an interrupted run of this id left a checkpoint."""
        return checkpoint_path(self.result_path(run_id)).exists()

    # ------------------------------------------------------------------ index
    def _raw_lines(self) -> Iterator[dict[str, Any]]:
        try:
            text = self.index_path.read_text()
        except FileNotFoundError:
            return
        for line in text.splitlines():
            line = line.strip()
            if not line:
                continue
            try:
                entry = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut by kill -9 mid-write: that run is re-indexed later
            if isinstance(entry, dict) and "run_id" in entry:
                yield entry

    def entries(self) -> dict[str, dict[str, Any]]:
        """Index entries of the present code by run id (deduplicated: its first line wins).

        Lines computed by other code are left out (module docstring: code identity).
        """
        code = code_key("simulate")
        out: dict[str, dict[str, Any]] = {}
        for entry in self._raw_lines():
            if entry.get("code") == code:
                out.setdefault(entry["run_id"], entry)
        return out

    def stale_entries(self) -> dict[str, dict[str, Any]]:
        """Index lines computed by other code whose run has no present-code line yet."""
        current = self.entries()
        code = code_key("simulate")
        out: dict[str, dict[str, Any]] = {}
        for entry in self._raw_lines():
            if entry.get("code") != code and entry["run_id"] not in current:
                out.setdefault(entry["run_id"], entry)
        return out

    def append(self, entry: dict[str, Any]) -> bool:
        """Append one index line unless the run is already indexed.

        Args:
            entry: JSON-serialisable mapping with a ``run_id``.

        Returns:
            ``True`` if a line was written.
        """
        if entry["run_id"] in self.entries():
            return False
        self.root.mkdir(parents=True, exist_ok=True)
        line = (json.dumps(entry, sort_keys=True) + "\n").encode()
        # If a previous writer was killed mid-line, start on a fresh line so this entry
        # stays parseable (the fragment is skipped on read).
        fd = os.open(self.index_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            size = os.fstat(fd).st_size
            if size:
                with open(self.index_path, "rb") as fh:
                    fh.seek(size - 1)
                    if fh.read(1) != b"\n":
                        line = b"\n" + line
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)
        return True

    def is_finished(self, run_id: str, identity: str) -> bool:
        """Whether a result file of this run exists with a matching identity and code."""
        path = self.result_path(run_id)
        if not path.exists():
            return False
        try:
            meta = read_meta(path)
        except Exception:  # noqa: BLE001 - an unreadable file counts as not finished
            return False
        return meta.get("identity") == identity and meta.get("code") == code_key("simulate")

    def rebuild_index(self) -> int:
        """Rewrite ``index.jsonl`` atomically from the result files (keeps known entries).

        Returns:
            Number of indexed runs.
        """
        known = self.entries()
        lines = []
        for path in sorted((self.root / "results").glob("*.npz")):
            if path.name.endswith(".ckpt.npz") or ".tmp" in path.name:
                continue
            rid = path.stem
            entry = known.get(rid)
            if entry is None:
                meta = read_meta(path)
                entry = make_entry(rid, meta, params={}, path=path, root=self.root)
            lines.append(json.dumps(entry, sort_keys=True))
        write_atomic(self.index_path, "".join(line + "\n" for line in lines))
        return len(lines)


def make_entry(
    run_id: str,
    meta: dict[str, Any],
    *,
    params: dict[str, Any],
    path: Path,
    root: Path,
    summary: dict[str, float] | None = None,
    wall_s: float | None = None,
) -> dict[str, Any]:
    """The index line of a finished run.

    Args:
        run_id: id of the run.
        meta: the result's ``meta`` dict.
        params: the grid values of the point.
        path: result file.
        root: store root (the entry stores the path relative to it).
        summary: time averages (``flockenv.simulate.summarize``).
        wall_s: wall time of the last segment (s).

    Returns:
        The entry.
    """
    return {
        "run_id": run_id,
        "path": os.path.relpath(path, root),
        "params": params,
        "sim": meta.get("sim", {}),
        "run": {k: v for k, v in meta.get("run", {}).items() if k != "output"},
        "N": meta.get("N"),
        "summary": summary or {},
        "wall_s": wall_s,
        "indexed": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "version": meta.get("version", {}),
        "code": meta.get("code"),
    }
