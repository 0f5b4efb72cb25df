"""Content-addressed files on disk: results that are costly to compute and cheap to store.

A file is named by the SHA-256 of everything its content is computed from (inputs, the
versions of the code that computes it), so a changed input is a miss, never a stale hit, and
a hit is bit-for-bit the arrays a fresh computation gives (``.npz``, float64). Where:
``$APS_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/aps`` (``~/.cache/aps``); never inside
the repository. Writes are atomic (a temporary file, then ``os.replace``), so processes that
start at once may share it; an unreadable file counts as a miss.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np


def cache_root() -> Path:
    """``$APS_CACHE_DIR``, else ``$XDG_CACHE_HOME/aps``, else ``~/.cache/aps``."""
    env = os.environ.get("APS_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "aps"


def dist_version(dist: str) -> str:
    """The installed version of distribution ``dist`` ('none' if absent)."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "none"


class Key:
    """A SHA-256 built from tagged parts (arrays by dtype, shape and bytes; files by content;
    anything else by ``repr``)."""

    def __init__(self, kind: str) -> None:
        self._h = hashlib.sha256(kind.encode())

    def arrays(self, **arrays: np.ndarray) -> Key:
        """Add named float arrays."""
        for name in sorted(arrays):
            a = np.ascontiguousarray(arrays[name], dtype=float)
            self._h.update(f"{name}:{a.shape};".encode())
            self._h.update(a.tobytes())
        return self

    def values(self, **values: object) -> Key:
        """Add named plain values (their ``repr``)."""
        for name in sorted(values):
            self._h.update(f"{name}={values[name]!r};".encode())
        return self

    def sources(self, *files: Path) -> Key:
        """Add the contents of source files (the code that computes the cached result)."""
        for f in sorted(files):
            self._h.update(f.name.encode())
            self._h.update(f.read_bytes() if f.is_file() else b"")
        return self

    def hexdigest(self) -> str:
        """The key."""
        return self._h.hexdigest()


def store(path: Path, **arrays: np.ndarray) -> bool:
    """Write ``arrays`` to ``path`` (``.npz``) atomically; False if it cannot be written."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".npz", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return True
    except OSError:
        return False


def load(path: Path) -> dict[str, np.ndarray] | None:
    """The arrays stored at ``path``, or None (absent or unreadable)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError, EOFError):
        return None
