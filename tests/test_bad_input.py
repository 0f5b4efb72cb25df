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
import signal
import struct
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import PAPER_PATH as PAPER
from conftest import ROOT
from test_offline_bad_input import ALIAS_BOMB

BAG_STEPS = 288  # the shared day: several MCAP chunks, so a cut file loses whole steps
MODULES = {"aps-run": "aps_bringup.run", "aps-bag": "aps_bag.cli", "aps-study": "aps_study.cli",
           "aps-design": "aps_design.cli", "aps-viz-snapshot": "aps_viz.snapshot"}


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


# ----- hostile MCAP files (issue 19, item 7), built record by record ---------------------------
MAGIC = b"\x89MCAP0\r\n"


def _rec(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _str(x: str) -> bytes:
    return struct.pack("<I", len(x)) + x.encode()


def _chunk(compression: str, payload: bytes, claimed: int, crc: int = 0) -> bytes:
    return _rec(0x06, struct.pack("<QQQI", 0, 0, claimed, crc) + _str(compression)
                + struct.pack("<Q", len(payload)) + payload)


def _mcap(*records: bytes) -> bytes:
    """Magic, header, the records, data end, footer, magic: a complete MCAP file; the first
    record after the header is at byte 30."""
    return (MAGIC + _rec(0x01, _str("ros2") + _str("x")) + b"".join(records)
            + _rec(0x0F, struct.pack("<I", 0)) + _rec(0x02, struct.pack("<QQI", 0, 0, 0))
            + MAGIC)


def _zstd_zeros(mib: int) -> bytes:
    import zstandard

    c = zstandard.ZstdCompressor().compressobj()  # streamed: no content size in the frame
    return b"".join([c.compress(b"\0" * 2**20) for _ in range(mib)] + [c.flush()])


def _lz4_zeros(mib: int) -> bytes:
    import lz4.frame

    return lz4.frame.compress(b"\0" * (mib * 2**20))


ZSTD_200 = _zstd_zeros(200)  # 200 MiB of zeros in ~6 KB
ZSTD_45 = _zstd_zeros(45)  # 45 MiB: a whole number of 9-byte empty records


def _chunk_offsets(data: bytes) -> list[int]:
    """Byte offsets of the Chunk records of an MCAP file (walked here, independently of the
    reader under test)."""
    pos, out = len(MAGIC), []
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            out.append(pos)
        if op == 0x02:
            break
        pos += 9 + length
    return out


def _crc_flip(d: Path, bag: Path) -> None:
    """A bag with uncompressed chunks and one flipped bit in a message's data: a CRC mismatch
    reported with the chunk's offset (before the fix: the changed message was decoded)."""
    from aps_bag.bagfile import BagWriter

    w = BagWriter(d / "plain", compression="none", chunk_bytes=300)
    w.add_topic("/chatter", "std_msgs/msg/String")
    for i in range(20):
        w.write("/chatter", 1000 + i, b"\x00\x01\x00\x00\x08\x00\x00\x00" + f"msg {i:03d}".encode())
    w.close()
    (f,) = (d / "plain").glob("*.mcap")
    data = bytearray(f.read_bytes())
    offsets = _chunk_offsets(bytes(data))
    assert len(offsets) >= 3
    target = offsets[1]
    i = data.index(b"msg 00", target)  # inside the second chunk's records
    data[i + 4] ^= 0x01
    f.write_bytes(bytes(data))
    for cmd in ("info", "count"):
        assert_one_line_error(cli("aps-bag", cmd, d / "plain"), "CRC mismatch",
                              f"chunk at byte {target}")


def _zstd_flip(d: Path, bag: Path) -> None:
    """One flipped bit in a recorded (zstd) bag's chunk: reported with that chunk's offset."""
    (f,) = bag.glob("*.mcap")
    data = bytearray(f.read_bytes())
    target = _chunk_offsets(bytes(data))[2]
    data[target + 9 + 40 + 200] ^= 0x10  # inside the compressed records of that chunk
    f.write_bytes(bytes(data))
    assert_one_line_error(cli("aps-bag", "info", bag), f"chunk at byte {target}")


def _symlink_outside(d: Path, bag: Path) -> None:
    """The bag's .mcap replaced by a symlink to a file outside the bag directory."""
    (f,) = bag.glob("*.mcap")
    outside = d / "elsewhere.mcap"
    shutil.move(f, outside)
    f.symlink_to(outside)
    for cmd in ("info", "reindex"):
        assert_one_line_error(cli("aps-bag", cmd, bag), "resolves outside the bag directory")


def _custom_data_alias(d: Path, bag: Path) -> None:
    """custom_data as an alias list: info says so in one line; reindex rebuilds the file."""
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    meta.write_text(text.replace("  custom_data:", "  custom_data: &c [*c0, *c0]\n"
                                 "  x_custom_data:", 1).replace(
        "rosbag2_bagfile_information:", "anchors: &c0 [1, 2]\nrosbag2_bagfile_information:", 1))
    assert_one_line_error(cli("aps-bag", "info", bag), "custom_data")
    p = cli("aps-bag", "reindex", bag)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert cli("aps-bag", "info", bag).returncode == 0


# ----- studies, designs, run numbers (issue 19, items 8 and 9) -----------------------------------
STUDY_OK = (f"name: t\nmodel: linear\npolicies: [periodic]\n"
            f"scenario: {ROOT / 'scenarios/paper_day.yaml'}\ndays: 0.05\n")


def study(name: str, text: str | bytes, *needles: str, absent: tuple[str, ...] = (),
          files: tuple = ()) -> tuple:
    return name, Case("aps-study", ("run", "{d}/sub/study.yaml", "--out", "{d}/o"), needles,
                      (("sub/study.yaml", text), *files), absent=absent)


def _parquet(table: dict) -> bytes:
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(pa.table(table), buf)
    return buf.getvalue()


def _design_with(old: str, new: str) -> str:
    text = (ROOT / "designs/adolescent001.yaml").read_text()
    assert old in text
    return text.replace(old, new, 1)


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
    fault("stall after run", "stall:\n  - {node: cgm, at_step: 50}\n", "stall[0].at_step"),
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
    # issue 19, item 7: hostile bags end in one line, bounded in time and memory
    ("info zstd bomb", Case("aps-bag", ("info", "{d}/b.mcap"),
                            ("chunk at byte 30", "209715200 bytes", "limit of 67108864"),
                            (("b.mcap", _mcap(_chunk("zstd", ZSTD_200, 200 * 2**20))),))),
    ("info zstd frame lies", Case("aps-bag", ("count", "{d}/b.mcap"),
                                  ("chunk at byte 30", "more than the 1000 bytes it claims"),
                                  (("b.mcap", _mcap(_chunk("zstd", ZSTD_200, 1000))),))),
    ("info chunks expand 100x", Case("aps-bag", ("info", "{d}/b.mcap"),
                                     ("compression bomb",), (("b.mcap", _mcap(
                                         *[_chunk("zstd", ZSTD_45, 45 * 2**20)] * 12)),))),
    ("info lz4 bomb", Case("aps-bag", ("info", "{d}/b.mcap"), ("chunk at byte 30", "limit"),
                           (("b.mcap", _mcap(_chunk("lz4", _lz4_zeros(70), 70 * 2**20))),))),
    ("info chunk claims 2^60", Case("aps-bag", ("info", "{d}/b.mcap"),
                                    ("chunk at byte 30", f"claims {2**60} bytes"),
                                    (("b.mcap", _mcap(_chunk("zstd", ZSTD_45, 2**60))),))),
    ("reindex record claims 2^60", Case("aps-bag", ("reindex", "{d}"),
                                        ("byte 30", f"claims {2**60} bytes", "beyond the end"),
                                        (("b.mcap", MAGIC + _rec(1, _str("ros2") + _str("x"))
                                          + struct.pack("<BQ", 3, 2**60) + b"abc"
                                          + _rec(2, struct.pack("<QQI", 0, 0, 0)) + MAGIC),))),
    ("chunk CRC mismatch", Case("aps-bag", (), check=_crc_flip)),
    ("zstd chunk bit flip", Case("aps-bag", (), check=_zstd_flip)),
    ("mcap symlink outside the bag", Case("aps-bag", (), check=_symlink_outside)),
    bag_meta("metadata 40 MB", "#" * (40 * 10**6) + "\n", "larger than the limit of 4194304"),
    bag_meta("metadata alias bomb", "rosbag2_bagfile_information:\n  custom_data:\n"
             + "".join("    " + ln + "\n" for ln in
                       ALIAS_BOMB.splitlines()),
             "aliases"),
    ("metadata custom_data alias list", Case("aps-bag", (), check=_custom_data_alias)),
    # issue 19, item 8: study files through the one capped YAML reader, grids capped
    study("study alias bomb", ALIAS_BOMB, "<yaml>",
          "nodes"),
    ("study /dev/zero", Case("aps-study", ("run", "/dev/zero", "--out", "{d}/o"),
                             ("/dev/zero", "larger than the limit"))),
    study("study scenario /dev/zero", STUDY_OK.replace(str(ROOT / "scenarios/paper_day.yaml"),
                                                       "/dev/zero"),
          "'scenario'", "/dev/zero", "larger than the limit"),
    study("study grid 10^7 tasks", STUDY_OK.replace("days: 0.05", "days: [" + ", ".join(
        f"{1 + i / 1000:g}" for i in range(1000)) + "]\nseeds: [" + ", ".join(
        map(str, range(10000))) + "]"), "10000000 tasks", "limit of 100000"),
    study("study days 1e308", STUDY_OK.replace("days: 0.05", "days: 1.0e+308"), "'days'",
          "<= 366"),
    study("study scenario outside quoted", STUDY_OK.replace(
        str(ROOT / "scenarios/paper_day.yaml"), "../secret.yaml"), "'scenario'",
        "../secret.yaml", absent=("SECRET_TOKEN", "hunter2"),
        files=(("secret.yaml", "SECRET_TOKEN: hunter2\n"),)),
    ("report corrupt parquet", Case("aps-study", ("report", "{d}/o"),
                                    ("bad.parquet", "not a readable results file"),
                                    (("o/results/bad.parquet", RANDOM),))),
    ("report foreign parquet", Case("aps-study", ("report", "{d}/o"),
                                    ("x.parquet", "not a results file of aps-study"),
                                    (("o/results/x.parquet", _parquet({"a": [1, 2]})),))),
    study("resume with corrupt parquet", STUDY_OK, "bad.parquet", "not a readable",
          files=(("o/results/bad.parquet", b"PAR1" + RANDOM),)),
    # issue 19, item 9: numbers in range at load, integer-overflow-safe
    run_arg("design alpha_cap 100000", "--config", "{d}/design.yaml", "--scenario",
            str(ROOT / "scenarios/patient_week.yaml"), needle="design.alpha_cap",
            files=(("design.yaml", _design_with("alpha_cap: 6", "alpha_cap: 100000")),)),
    run_arg("design basal 400 digits", "--config", "{d}/design.yaml", "--scenario",
            str(ROOT / "scenarios/patient_week.yaml"), needle="design.yaml",
            files=(("design.yaml", _design_with("basal_u_per_h: 0.8361353339990045",
                                                "basal_u_per_h: " + "9" * 400)),)),
    scenario("scenario initial_state 1e308", "initial_state: [1.0e+308, 0, 0]\n"
             "disturbance: {type: random}\n", "initial_state", "[-10000, 10000]"),
    scenario("scenario seed -5", "seed: -5\ndisturbance: {type: random}\n", "seed",
             "[0, 4294967295]"),
    scenario("scenario noise 1e308", "disturbance:\n  type: meals\n  meals: [{step: 1, value: 1}]"
             "\n  noise: {low: -1.0e+308, high: 1.0e+308}\n", "disturbance.noise"),
    scenario("scenario step 400 digits", "disturbance:\n  type: meals\n  meals: [{step: "
             + "9" * 400 + ", value: 1}]\n", "meals[0].step"),
    fault("meal w 1e308", "disturbance:\n  - {step: 2, w: [1.0e+308]}\n", "disturbance[0].w"),
    fault("seed 400 digits", "seed: " + "9" * 400 + "\n", "seed"),
    run_arg("system A 1e308", "--config", "{d}/sys.yaml", needle="A: entries must be in",
            files=(("sys.yaml", PAPER.read_text().replace("A: [[2.91,", "A: [[1.0e+308,")),)),
    ("snapshot out /dev/full", Case("aps-viz-snapshot", ("{bag}", "--out", "/dev/full"),
                                    ("/dev/full",))),
    ("design table corrupt summary", Case("aps-design", ("table", "--designs", "{d}"),
                                          ("summary.json",), (("summary.json", "{\"rows\": [{"),))),
    ("design table foreign summary", Case("aps-design", ("table", "--designs", "{d}"),
                                          ("summary.json", "not a summary.json"),
                                          (("summary.json", '{"rows": [{"a": 1}], "meta": {}}'),))),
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
        f.parent.mkdir(parents=True, exist_ok=True)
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


def test_a_second_run_on_an_out_in_use_is_one_line(tmp_path: Path) -> None:
    """Issue 19, item 6: while one ``aps-run`` runs (past its first step), a second one on the
    same --out is refused (one line naming the problem, exit 2) without touching the first
    one's keys or files; the first one goes on (its steps keep coming) and ends as asked.

    The first run is one that cannot end by itself while the second starts (1,000 realtime
    steps, 8 min), stopped by SIGINT once the second is refused: a short first run (12 steps,
    6 s) had ended before the second's imports were done on a loaded machine (a CI at load
    20), and the second then ran."""
    from test_run_files import LiveRun

    out = tmp_path / "out"
    first = LiveRun(out, "--mode", "realtime", "--rate", "600", "--steps", "1000", "--no-bag")
    first.wait_for_step(1)
    keys = {p.name: p.read_bytes() for p in out.glob("*.key")}
    assert keys
    second = cli("aps-run", "--config", PAPER, "--steps", "3", "--no-bag", "--out", out)
    assert_one_line_error(second, str(out), "in use by another run", f"pid {first.proc.pid}")
    assert {p.name: p.read_bytes() for p in out.glob("*.key")} == keys
    first.wait_for_step(first.step() + 1)  # unaffected: still stepping
    first.proc.send_signal(signal.SIGINT)
    rc, err = first.finish()
    assert rc == 130, err[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True and 1 <= s["steps_completed"] < 1000
    # Released with the run: the next one on the same --out runs.
    third = cli("aps-run", "--config", PAPER, "--steps", "2", "--no-bag", "--out", out)
    assert third.returncode == 0, third.stderr[-2000:]
