"""Bad input, through the real command lines (subprocesses): one line, exit 2, no traceback.

One table: each row is a command (``aps-run`` or ``aps-bag``), the files it is given and what
the single error line must name. ``aps-run`` rows must fail before any node starts (the
harness writes ``params.yaml`` just before it starts the nodes, so it must not exist). The
``aps-bag`` rows use a copy of the bag of the session's shared self-triggered day
(tests/conftest.py, ``paper_run``: a real recorded run); the truncated-bag row
instead checks that ``aps-bag count`` says the bag is incomplete and counts only over the
steps it covers, compared with the complete bag's own transmissions.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "offline/configs/paper.yaml"
DAY = ROOT / "scenarios/paper_day.yaml"
BAG_STEPS = 288  # the shared day: several MCAP chunks, so a cut file loses whole steps
MODULES = {"aps-run": "aps_bringup.run", "aps-bag": "aps_bag.cli"}


def cli(tool: str, *args: object, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``tool`` (as its console script would) from the repository root."""
    return subprocess.run([sys.executable, "-m", MODULES[tool], *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, check=False)


def assert_one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """Exit 2, exactly one line on stderr, no traceback, naming every needle."""
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-500:], proc.stderr[-2000:])
    lines = proc.stderr.strip("\n").splitlines()
    assert len(lines) == 1, proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def recorded(paper_run) -> Path:
    """A bag recorded by a real run (the directory of that run; shared: copy before use)."""
    s = paper_run("self-triggered")
    assert s["steps"] == BAG_STEPS
    return Path(s["out_dir"])


# ----- the table ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One bad input. ``files``: name -> text or bytes written into the case's directory;
    ``args``: the command's arguments, with ``{d}`` the case directory and ``{bag}`` a copy of
    the recorded bag; ``needles``: what the one error line must contain. ``check`` replaces
    the one-line-error check."""

    tool: str
    args: tuple[str, ...]
    needles: tuple[str, ...] = ()
    files: tuple[tuple[str, str | bytes], ...] = ()
    check: Callable | None = None
    absent: tuple[str, ...] = ()  # strings the error line must not contain


RUN = ("--config", str(PAPER), "--steps", "5", "--no-bag", "--out", "{d}/out")


def fault(name: str, text: str, *needles: str, absent: tuple[str, ...] = ()) -> tuple:
    return name, Case("aps-run", (*RUN, "--faults", "{d}/f.yaml"), needles or (name,),
                      (("f.yaml", text),), absent=absent)


def scenario(name: str, text: str, *needles: str) -> tuple:
    return name, Case("aps-run", (*RUN, "--scenario", "{d}/s.yaml"), needles,
                      (("s.yaml", text),))


def run_arg(name: str, *args: str, needle: str, files: tuple = ()) -> tuple:
    return name, Case("aps-run", (*RUN, *args), (needle,), files)


def bag_meta(name: str, content: str | bytes, *needles: str, cmd: str = "info") -> tuple:
    return name, Case("aps-bag", (cmd, "{bag}"), ("metadata.yaml", *needles),
                      (("metadata.yaml", content),))


def _truncated_count(d: Path, bag: Path) -> None:
    """A cut .mcap: exit 0 with a warning that names the truncation, what was recovered and
    up to which step, and counts equal to the complete bag's over the covered steps."""
    full = json.loads(cli("aps-bag", "count", bag, "--json").stdout)
    (mcap,) = bag.glob("*.mcap")
    data = mcap.read_bytes()
    cut = d / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.4)])
    p = cli("aps-bag", "count", cut, "--json")
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    (warning,) = p.stderr.strip().splitlines()
    c = json.loads(p.stdout)
    assert c["incomplete"] is True and c["steps_expected"] == full["steps"] == BAG_STEPS
    covered = c["steps"]
    assert 0 < covered < BAG_STEPS
    assert c["last_step_covered"] == covered - 1
    for needle in ("truncated", "cut.mcap", f"recovered {c['recovered_messages']} messages",
                   f"steps 0..{covered - 1} of {BAG_STEPS}"):
        assert needle in warning, (needle, warning)
    expected_tx = [t for t in full["transmission_steps"] if t < covered]
    assert c["transmission_steps"] == expected_tx
    assert c["transmissions"] == len(expected_tx)
    assert c["periodic_transmissions"] == covered
    assert c["reduction_percent"] == pytest.approx(100 * (1 - len(expected_tx) / covered),
                                                   abs=1e-3)
    text = cli("aps-bag", "count", cut)
    assert text.returncode == 0 and "WARNING: bag incomplete" in text.stdout
    assert full["incomplete"] is False  # the complete bag is not flagged


RANDOM = bytes(range(256)) * 4 + os.urandom(512)
CASES = dict([
    # fault files: a typo must not silently inject nothing
    fault("link", "link:\n  cgm_to_controller: {loss: 0.1}\n"),
    fault("kills", "kills:\n  - {node: pump, at_step: 2}\n"),
    fault("restart_afer", "kill:\n  - {node: pump, at_step: 2, restart_afer: 1}\n"),
    fault("loss typo", "links:\n  cgm_to_controller: {los: 0.1}\n", "los"),
    fault("delay key typo", "links:\n  cgm_to_controller: {delay: {step: [3]}}\n", "step"),
    fault("links list", "links: [cgm_to_controller]\n", "links"),
    fault("delay list", "links:\n  cgm_to_controller: {delay: [1, 2]}\n", "delay"),
    fault("kill int", "kill: 5\n", "kill"),
    fault("kill bool step", "kill:\n  - {node: pump, at_step: true}\n", "kill[0].at_step"),
    fault("kill after run", "kill:\n  - {node: pump, at_step: 50}\n", "kill[0].at_step"),
    fault("loss nan", "links:\n  cgm_to_controller: {loss: .nan}\n", "loss"),
    fault("meal w string", "disturbance:\n  - {step: 2, w: [\"a\"]}\n", "disturbance[0].w"),
    fault("meal w length", "disturbance:\n  - {step: 2, w: [1, 2]}\n", "disturbance[0].w"),
    fault("malformed after run", "malformed:\n  - {step: 9, kind: nan_measurement}\n",
          "malformed[0].step"),
    fault("rogue typo", "rogue: {from_step: 2, evry: 3}\n", "evry"),
    fault("rogue after run", "rogue: {from_step: 7}\n", "rogue.from_step"),
    fault("drop after run", "links:\n  controller_to_pump: {drop_steps: [2, 8]}\n",
          "links.controller_to_pump.drop_steps"),
    ("binary fault file", Case("aps-run", (*RUN, "--faults", "{d}/f.yaml"),
                               ("fault file", "f.yaml"), (("f.yaml", RANDOM),),
                               absent=("--schedule",))),
    # scenarios: refused before the nodes start
    scenario("scenario meal value string", "disturbance:\n  type: meals\n  meals:\n"
             "    - {step: 1, value: [\"a\"]}\n", "meals[0].value"),
    scenario("scenario unknown key", "seeds: 3\ndisturbance: {type: random}\n", "seeds"),
    scenario("scenario initial state length", "initial_state: [0, 0]\n"
             "disturbance: {type: random}\n", "initial_state"),
    scenario("scenario meal value length", "disturbance:\n  type: meals\n  meals:\n"
             "    - {step: 1, value: [1, 2]}\n", "meals[0].value"),
    scenario("scenario binary", RANDOM, "s.yaml"),
    # aps-run options
    run_arg("steps huge", "--steps", "1000000000", needle="--steps"),
    run_arg("steps zero", "--steps", "0", needle="--steps"),
    run_arg("rate nan", "--mode", "realtime", "--rate", "nan", needle="--rate"),
    run_arg("rate inf", "--rate", "inf", needle="--rate"),
    run_arg("rate negative", "--rate", "-1", needle="--rate"),
    run_arg("seed", "--seed", "-3", needle="--seed"),
    run_arg("schedule letters", "--policy", "schedule", "--schedule", "0,a", needle="--schedule"),
    run_arg("out is a file", "--out", "{d}/file", needle="--out", files=(("file", "x"),)),
    # aps-bag: not a bag
    ("info random bytes", Case("aps-bag", ("info", "{d}/r.mcap"), ("not an MCAP file",),
                               (("r.mcap", RANDOM),))),
    ("info text file", Case("aps-bag", ("info", "{d}/t.mcap"), ("not an MCAP file",),
                            (("t.mcap", "just some text\n"),))),
    ("count random bag dir", Case("aps-bag", ("count", "{d}"), ("not an MCAP file",),
                                  (("x.mcap", RANDOM),))),
    ("reindex random bag dir", Case("aps-bag", ("reindex", "{d}"), ("not an MCAP file",),
                                    (("x.mcap", RANDOM),))),
    # aps-bag: a real bag with a bad metadata.yaml
    bag_meta("metadata random bytes", RANDOM),
    bag_meta("metadata invalid yaml", "rosbag2_bagfile_information: {version: [\n"),
    bag_meta("metadata a list", "- 1\n- 2\n", "rosbag2_bagfile_information"),
    bag_meta("metadata topics int", "rosbag2_bagfile_information:\n"
             "  storage_identifier: mcap\n  topics_with_message_count: 5\n",
             "topics_with_message_count"),
    bag_meta("metadata topic without name", "rosbag2_bagfile_information:\n"
             "  storage_identifier: mcap\n  topics_with_message_count:\n"
             "    - {topic_metadata: {type: 3}}\n", "topic_metadata", cmd="count"),
    bag_meta("metadata file path escapes", "rosbag2_bagfile_information:\n"
             "  storage_identifier: mcap\n  relative_file_paths: [../../etc/passwd]\n",
             "relative_file_paths"),
    # aps-bag options
    ("replay rate nan", Case("aps-bag", ("replay", "{bag}", "--rate", "nan"), ("--rate",))),
    ("replay loops 0", Case("aps-bag", ("replay", "{bag}", "--loops", "0"), ("--loops",))),
    ("report out is a file", Case("aps-bag", ("report", "{bag}", "--out", "{d}/file"),
                                  ("--out",), (("file", "x"),))),
    # a truncated bag is not bad input, but must say what it could recover
    ("count truncated mcap", Case("aps-bag", (), check=_truncated_count)),
])


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input(name: str, tmp_path: Path, recorded: Path) -> None:
    case = CASES[name]
    d = tmp_path / "case"
    d.mkdir()
    bag = tmp_path / "bag"
    shutil.copytree(recorded / "bag", bag)
    target = bag if any(f == "metadata.yaml" for f, _ in case.files) else d
    for fname, content in case.files:
        f = target / fname
        f.write_bytes(content) if isinstance(content, bytes) else f.write_text(content)
    if case.check is not None:
        case.check(d, bag)
        return
    args = [a.replace("{d}", str(d)).replace("{bag}", str(bag)) for a in case.args]
    line = assert_one_line_error(cli(case.tool, *args), *case.needles)
    for a in case.absent:
        assert a not in line, line
    if case.tool == "aps-run":  # refused before any node started, nothing written
        out = Path(args[len(args) - 1 - args[::-1].index("--out") + 1])  # the last --out wins
        given = dict(case.files).get(out.name) if out.parent == d else None
        if given is not None:  # --out names a file of the case: left as it was
            assert out.is_file() and out.read_text() == given
        assert not (out / "params.yaml").exists()
