"""Where a study's inputs are: the repository root (default designs and scenarios)."""

from __future__ import annotations

from pathlib import Path


def repo_root() -> Path:
    """The repository root (the directory holding ``designs/`` and ``scenarios/``), found
    from this file's location, so the default paths work from any directory."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "scenarios").is_dir() and (parent / "offline").is_dir():
            return parent
    return Path.cwd()
