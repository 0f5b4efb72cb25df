"""Issue 19, item 5: a run's key files, through the real ``aps-run`` (a separate process).

Keys are created with O_EXCL|O_NOFOLLOW (a planted symlink is removed, never written through;
a directory in a key's place is one line, no traceback) and removed when the run ends.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "offline/configs/paper.yaml"


def aps_run(out: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aps_bringup.run", "--config", PAPER,
                           "--no-bag", "--steps", "3", "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, check=False)


def test_planted_symlink_not_written_and_keys_removed(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "precious.txt"
    target.write_text("precious\n")
    os.chmod(target, 0o644)
    (out / "controller.key").symlink_to(target)
    p = aps_run(out)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert target.read_text() == "precious\n"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert not list(out.glob("*.key"))  # removed after the run


def test_directory_in_a_keys_place_is_one_line(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "cgm.key").mkdir(parents=True)
    p = aps_run(out)
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    assert p.returncode != 0
    errors = [ln[ln.index("aps-run: error:"):] for ln in p.stderr.replace("\r", "\n").splitlines()
              if "aps-run: error:" in ln]
    assert len(errors) == 1 and "cgm.key" in errors[0], p.stderr[-2000:]
