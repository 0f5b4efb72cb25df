"""Where a study's inputs are: the repository root (default designs and scenarios) and the
patients a ``--patients`` option names."""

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


def select_patients(spec: str) -> list[str]:
    """``all``, a group (``adolescent``, ``adult``, ``child``) or a comma-separated list."""
    from aps_plant.patient import patient_names

    names = patient_names()
    out: list[str] = []
    for item in [s.strip() for s in spec.split(",") if s.strip()]:
        if item == "all":
            out += names
        elif item in ("adolescent", "adult", "child"):
            out += [n for n in names if n.startswith(item + "#")]
        elif item in names:
            out.append(item)
        else:
            raise ValueError(f"--patients: unknown patient or group {item!r}")
    return list(dict.fromkeys(out))
