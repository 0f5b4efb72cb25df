"""Issue 19, item 5: a run's key files, through the real ``aps-run`` (a separate process).

Keys are created with O_EXCL|O_NOFOLLOW (a planted symlink is removed, never written through;
a directory in a key's place is one line, no traceback) and removed when the run ends (kept
with --keep-keys); every output is owner-only whatever the umask; SIGINT / SIGTERM mid-run
stop every node and leave a summary marked ``interrupted`` (item 6).
"""

from __future__ import annotations

import json
import os
import re
import signal
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from aps_bringup.config import KEY_NAMES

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


def test_out_dir_locks_are_all_or_none_and_held_by_the_with_block(tmp_path: Path) -> None:
    """``lock_out_dirs`` (aps-run's and aps-start's --out): a busy directory keeps none of the
    others locked; the ``with`` block holds every lock, its end (a return too) drops them."""
    from aps_bringup.rundir import OutDirBusy, OutDirLock, lock_out_dirs

    a, b = tmp_path / "a", tmp_path / "b"
    held_b = lock_out_dirs([b])
    with pytest.raises(OutDirBusy):
        lock_out_dirs([a, b])
    OutDirLock(a).release()  # a was not kept when b was refused
    held_b.release()

    def hold_and_return() -> str:
        with lock_out_dirs([a, b]):
            for d in (a, b):
                with pytest.raises(OutDirBusy):
                    OutDirLock(d)
            return "done"
    assert hold_and_return() == "done"
    lock_out_dirs([a, b]).release()  # both free again


# ----- a run's processes and files: signals, modes, keys kept on request ---------------------

class LiveRun:
    """``aps-run`` as a separate process whose progress (the tqdm bar on stderr: ``k/N``) is
    read as it comes, so a test acts once the run has really advanced (no sleeps)."""

    STEP = re.compile(r"(\d+)/(\d+) \[")

    def __init__(self, out: Path, *args: str, umask: int = -1) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "aps_bringup.run", "--config", str(PAPER), *args,
             "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            umask=umask)
        self.stderr = b""
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while chunk := self.proc.stderr.read1(4096):
            with self._cond:
                self.stderr += chunk
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def step(self) -> int:
        found = self.STEP.findall(self.stderr.decode(errors="replace"))
        return int(found[-1][0]) if found else -1

    def wait_for_step(self, step: int, timeout: float = 300) -> None:
        """Block until the bar shows ``step`` (or the process ends: a failure)."""
        with self._cond:
            ok = self._cond.wait_for(lambda: self.step() >= step or self.proc.poll()
                                     is not None and not self._reader.is_alive(), timeout)
        assert ok and self.step() >= step, self.stderr.decode(errors="replace")[-2000:]

    def children(self) -> list[int]:
        """The node processes (direct children) of the run."""
        text = Path(f"/proc/{self.proc.pid}/task/{self.proc.pid}/children").read_text()
        return [int(p) for p in text.split()]

    def finish(self, timeout: float = 300) -> tuple[int, str]:
        rc = self.proc.wait(timeout=timeout)
        self._reader.join(timeout=30)
        self.proc.stdout.close()
        return rc, self.stderr.decode(errors="replace")


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_mid_run_stops_every_node_and_writes_the_summary(tmp_path: Path,
                                                                   sig: int) -> None:
    """Issue 19, item 6: SIGINT / SIGTERM to ``aps-run`` alone (not its process group) once
    the plant is past step 3 of 60 (realtime, 0.5 s a step): every node process stopped, a
    summary marked ``interrupted`` with the steps seen, no traceback, exit 128 + signal."""
    out = tmp_path / "out"
    run = LiveRun(out, "--mode", "realtime", "--rate", "600", "--steps", "60")
    run.wait_for_step(3)
    nodes = run.children()
    assert len(nodes) >= 4, nodes  # plant, cgm, controller, pump, recorder
    run.proc.send_signal(sig)
    rc, err = run.finish()
    assert rc == 128 + sig, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    assert [ln for ln in err.replace("\r", "\n").splitlines() if "interrupted by" in ln], err
    assert not [p for p in nodes if _alive(p)], "node processes left running"
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True and s["interrupted_by"] == signal.Signals(sig).name
    assert 3 <= s["steps_completed"] < 60
    # The figures of the steps seen: every key a finished run has, the trace up to there.
    for k in ("steps", "transmissions", "fallback_steps", "state_violations_total",
              "unauthenticated_accepted", "glucose_min_mg_dl"):
        assert k in s, k
    trace = json.loads((out / "trace.json").read_text())
    assert max(trace["step"]) == s["steps_completed"]
    assert not list(out.glob("*.key"))


def _modes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): stat.S_IMODE(p.lstat().st_mode)
            for p in [root, *root.rglob("*")]}


@pytest.mark.parametrize("umask", [0o022, 0o077], ids=["umask022", "umask077"])
def test_outputs_are_private_and_keys_kept_only_on_request(tmp_path: Path, umask: int) -> None:
    """Issue 19, item 5: whatever the umask, the run directory is 0700 and every output
    (summary, trace, params, logs, the bag) is 0600 / 0700; keys are removed after the run,
    or left (0600) with --keep-keys. Under umask 077 the run works as it does otherwise."""
    out = tmp_path / "out"
    keep = ("--keep-keys",) if umask == 0o077 else ()
    run = LiveRun(out, "--steps", "3", *keep, umask=umask)
    rc, err = run.finish()
    assert rc == 0, err[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["steps_completed"] == 3 and s["interrupted"] is False
    assert s["bag_messages_lost"] == 0
    modes = _modes(out)
    assert modes["."] == 0o700 and modes["bag"] == 0o700
    assert {"summary.json", "trace.json", "params.yaml", "plant.log"} <= set(modes)
    wrong = {p: oct(m) for p, m in modes.items()
             if m != (0o700 if (out / p).is_dir() else 0o600)}
    assert not wrong, wrong
    keys = sorted(p.name for p in out.glob("*.key"))
    assert keys == (sorted(f"{n}.key" for n in KEY_NAMES) if keep else [])


def test_a_node_that_does_not_exit_0_fails_the_run(tmp_path: Path, monkeypatch, capfd) -> None:
    """aps-run exits 1 and names the node when a node's process ends with another code than
    0, although the run itself completed (its summary is written). Made to happen by undoing
    the supervisor's wait after a cleanup (Supervisor._settle) while the managed nodes are
    still releasing (a slow_release longer than their stop deadline): they are cut at the
    stop, exit 130 (what fresh-clone CIs saw before that wait existed)."""
    import yaml
    from aps_bringup import lifecycle
    from aps_bringup.run import main
    from aps_common.node_main import STOP_GRACE_S

    faults = tmp_path / "slow.yaml"
    faults.write_text(yaml.safe_dump({"name": "slow", "slow_release": [
        {"node": "controller", "seconds": STOP_GRACE_S + 1.0}]}))
    monkeypatch.setattr(lifecycle.Supervisor, "_settle", lambda *a, **k: None)
    out = tmp_path / "run"
    rc = main(["--config", str(PAPER), "--steps", "6", "--no-bag",
               "--faults", str(faults), "--out", str(out)])
    err = capfd.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 6 and summary["exit_codes"]["controller"] != 0
    assert rc == 1, err
    lines = [ln for ln in err.splitlines() if ln.startswith("aps-run: error:")]
    assert len(lines) == 1 and "controller exited with" in lines[0], err
