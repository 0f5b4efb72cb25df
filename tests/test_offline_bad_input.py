"""Bad input to ``aps-offline`` (issue 12, items 3 and 4), through the real CLI.

Table-driven: each case builds its input files in a temporary directory, runs
``python -m aps_offline.cli`` as a subprocess and expects exit code 2, nothing on stdout and
one line on stderr naming the problem (no traceback). Then the budget and α-cap behaviour
that the same items ask for, also through the CLI.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from aps_offline.design import load_design
from aps_offline.system import MAX_YAML_BYTES, MAX_YAML_NODES
from conftest import PAPER_PATH as PAPER
from conftest import ROOT

PRINTED = ROOT / "offline" / "configs" / "paper_as_printed.yaml"
TIMEOUT_S = 240

#: A "billion laughs" document: 315 bytes, 9^8 = 43 million strings once aliases expand.
ALIAS_BOMB = "".join(
    [f'{"abcdefgh"[0]}: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n']
    + [f"{c}: &{c} [{','.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefg", "bcdefgh")]
    + ["A: [*h]\n"])

#: A stable 2-state chain with a small disturbance: open-loop robust for every horizon, so
#: safe_time stops at --j-max with X_j = C∞ (independently: with u = 0 and w in [0, 0.1],
#: the state stays in C∞'s neighbourhood of the origin for ever; the CLI must say "capped").
TWO_STATE = """name: two_state_chain
A: [[0.5, 0.0], [0.5, 0.5]]
B: [[1.0], [0.0]]
E: [[0.0], [1.0]]
C: [[0, 1]]
state:       {lower: [-30, -30], upper: [30, 30]}
input:       {lower: [-10], upper: [10]}
disturbance: {lower: [0], upper: [0.1]}
"""


def run_cli(*args: object, timeout: float = TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aps_offline.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT, check=False)


def write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text)
    return p


def big_file(tmp: Path, size: int) -> Path:
    """A syntactically valid YAML system file padded with a comment to ``size`` bytes."""
    head = PAPER.read_text()
    p = tmp / "big.yaml"
    p.write_text(head + "#" + "x" * (size - len(head.encode()) - 2) + "\n")
    assert p.stat().st_size == size
    return p


# (id, build(tmp) -> argv, words the one line must contain)
CASES: list[tuple[str, Callable[[Path], list], tuple[str, ...]]] = [
    ("alias-bomb", lambda t: ["invariant", "--config", write(t, "bomb.yaml", ALIAS_BOMB)],
     ("<yaml>", f"more than {MAX_YAML_NODES} nodes")),
    ("alias-bomb-reproduce", lambda t: ["reproduce", "--config",
                                        write(t, "bomb.yaml", ALIAS_BOMB), "--out", t / "o"],
     ("<yaml>", "aliases")),
    ("file-one-byte-too-big", lambda t: ["invariant", "--config",
                                         big_file(t, MAX_YAML_BYTES + 1)],
     ("<file>", f"{MAX_YAML_BYTES} bytes")),
    ("file-50MB", lambda t: ["safe-time", "--config", big_file(t, 50 * 10**6)],
     ("<file>", "larger than the limit")),
    ("deeply-nested", lambda t: ["invariant", "--config",
                                 write(t, "deep.yaml", "A: " + "[" * 100000 + "]" * 100000)],
     ("<yaml>",)),
    ("j-max-negative", lambda t: ["safe-time", "--config", PAPER, "--j-max", "-1"],
     ("--j-max", "in [1, 10000]", "-1")),
    ("j-max-zero", lambda t: ["safe-time", "--config", PAPER, "--j-max", "0"],
     ("--j-max", "in [1, 10000]")),
    ("j-max-zero-reproduce", lambda t: ["reproduce", "--config", PAPER, "--j-max", "0",
                                        "--out", t / "o"], ("--j-max",)),
    ("j-max-not-int", lambda t: ["safe-time", "--config", PAPER, "--j-max", "abc"],
     ("--j-max", "abc")),
    ("time-budget-nan", lambda t: ["reproduce", "--config", PRINTED, "--time-budget", "nan",
                                   "--out", t / "o"], ("--time-budget", "nan")),
    ("time-budget-negative", lambda t: ["reproduce", "--config", PAPER, "--time-budget", "-5",
                                        "--out", t / "o"], ("--time-budget", "positive")),
    ("time-budget-zero", lambda t: ["invariant", "--config", PAPER, "--time-budget", "0"],
     ("--time-budget",)),
    ("memory-budget-nan", lambda t: ["verify", "--config", PAPER, "--memory-budget", "nan"],
     ("--memory-budget",)),
    ("facet-budget-zero", lambda t: ["invariant", "--config", PAPER, "--facet-budget", "0"],
     ("--facet-budget", "in [1, 10000000]")),
    ("max-iter-zero", lambda t: ["invariant", "--config", PAPER, "--max-iter", "0"],
     ("--max-iter",)),
    ("horizon-zero", lambda t: ["reproduce", "--config", PAPER, "--horizon", "0",
                                "--out", t / "o"], ("--horizon",)),
    ("unknown-subcommand", lambda t: ["solve", "--config", PAPER], ("invalid choice",)),
    # issue 19, item 9: numbers out of range, integer overflow, outputs that cannot be written
    ("A-400-digit-integer", lambda t: ["invariant", "--config", with_A(t, "1" + "0" * 400)],
     ("A", "entries must be in [-1e+06, 1e+06]")),
    ("A-1e308", lambda t: ["invariant", "--config", with_A(t, "1.0e+308")],
     ("A", "[-1e+06, 1e+06]")),
    ("A-1e200-verify", lambda t: ["verify", "--config", with_A(t, "1.0e+200")], ("A",)),
    ("bound-minus-1e308", lambda t: ["invariant", "--config", write(
        t, "b.yaml", PAPER.read_text().replace("input:       {lower: [-10]",
                                               "input:       {lower: [-1.0e+308]"))],
     ("input.lower", "[-1e+09, 1e+09]")),
    ("bound-400-digits", lambda t: ["invariant", "--config", write(
        t, "b.yaml", TWO_STATE.replace("upper: [0.1]", "upper: [" + "9" * 400 + "]"))],
     ("disturbance.upper",)),
    ("json-dev-full", lambda t: ["invariant", "--config", PAPER, "--json", "/dev/full"],
     ("--json", "/dev/full", "No space left")),
    ("json-missing-dir", lambda t: ["invariant", "--config", PAPER, "--json",
                                    t / "nowhere" / "c.json"], ("--json", "does not exist")),
    ("reproduce-out-is-a-file", lambda t: ["reproduce", "--config", PAPER, "--out",
                                           write(t, "file", "x")], ("--out", "not a directory")),
    ("memory-budget-1e-6", lambda t: ["verify", "--config", PAPER, "--memory-budget", "1e-6"],
     ("--memory-budget", "[256, 1.04858e+06]", "1e-06")),
    ("time-budget-inf", lambda t: ["invariant", "--config", PAPER, "--time-budget", "inf"],
     ("--time-budget", "(0, 604800]", "inf")),
    ("schedule-horizon-1e12", lambda t: ["schedule", "--alpha", "3", "--horizon",
                                         str(10**12), "0", "3"], ("--horizon", "[1, 1000000]")),
    ("schedule-step-400-digits", lambda t: ["schedule", "--alpha", "3", "0", "9" * 400],
     ("steps", "[0, 1000000]")),
    ("j-max-huge", lambda t: ["safe-time", "--config", PAPER, "--j-max", str(10**9)],
     ("--j-max", "[1, 10000]")),
]


#: Cases whose output fails only when it is written, after the computation has printed.
WRITES_AFTER_COMPUTING = {"json-dev-full"}


def with_A(tmp: Path, value: str) -> Path:
    """The paper's system file with A[0][0] replaced by ``value`` (written as given)."""
    text = PAPER.read_text()
    assert "A: [[2.91," in text
    return write(tmp, "a.yaml", text.replace("A: [[2.91,", f"A: [[{value},"))


@pytest.mark.parametrize(("build", "needles"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_input_one_line_exit_2(tmp_path, build, needles, request):
    proc = run_cli(*build(tmp_path))
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    if request.node.callspec.id not in WRITES_AFTER_COMPUTING:
        assert proc.stdout == ""
    lines = proc.stderr.strip("\n").splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("aps-offline: error: "), lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])


# ----- budgets and the α cap ----------------------------------------------------------------
def test_printed_model_stops_at_the_time_budget_inside_an_iteration(tmp_path):
    """With the facet budget out of the way, the time budget ends the iteration (exit 3)."""
    proc = run_cli("reproduce", "--config", PRINTED, "--out", tmp_path, "--time-budget", "3",
                   "--facet-budget", "1000000")
    assert proc.returncode == 3, proc.stdout + proc.stderr
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["status"] == "not_converged"
    assert "time budget of 3 s exhausted" in proc.stdout
    assert res["facet_growth"] == sorted(res["facet_growth"])


def test_printed_model_facet_budget(tmp_path):
    proc = run_cli("invariant", "--config", PRINTED, "--facet-budget", "50")
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "exceeds 50" in proc.stdout


def test_alpha_capped_and_bounded_cross_check(tmp_path):
    """2-state chain: α = j_max reported as capped; the projection cross-check is cut off by
    its budget without holding up the answer (results.json is complete either way)."""
    cfg = write(tmp_path, "two.yaml", TWO_STATE)
    out = tmp_path / "out"
    # The projection method at j = 30 lifts to 32 dimensions: 1 s cannot finish it, so the
    # cut-off is certain, not a matter of machine speed (C∞ and α keep the default budget).
    proc = run_cli("reproduce", "--config", cfg, "--out", out, "--j-max", "30",
                   "--cross-check-budget", "1")
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 0, proc.stdout + proc.stderr
    res = json.loads((out / "results.json").read_text())
    assert res["alpha"] == 30 and res["alpha_capped"] is True
    assert "alpha_capped: true" in proc.stdout
    assert all(r["equals_C"] for r in res["safe_time_table"])
    assert res["cross_check_complete"] is False
    j = res["cross_checked_up_to_j"]
    assert f"not cross-checked beyond j = {j}" in proc.stdout and j < 30
    assert "1 s budget (--cross-check-budget)" in proc.stdout
    assert res["methods_agree"] is True


def test_alpha_not_capped_on_the_paper(tmp_path):
    proc = run_cli("safe-time", "--config", PAPER)
    assert proc.returncode == 0, proc.stderr
    assert "alpha = 3\n" in proc.stdout and "capped" not in proc.stdout


def test_design_exposes_alpha_capped(tmp_path):
    capped = load_design(write(tmp_path, "two.yaml", TWO_STATE))
    assert capped.alpha_capped is True and capped.alpha == 20  # safe_time's default j_max
    paper = load_design(PAPER)
    assert paper.alpha_capped is False and paper.alpha == 3


#: x2 doubles each step and no input reaches it: the iterates {|x2| <= 2^-k} flatten onto
#: x2 = 0, which is no full-dimensional set (found in ~24 iterations, rtol 1e-7).
FLAT = """name: flattening
A: [[0.5, 0], [0, 2]]
B: [[1], [0]]
E: [[1], [0]]
C: [[1, 0]]
state: {lower: [-1, -1], upper: [1, 1]}
input: {lower: [-1], upper: [1]}
disturbance: {lower: [-0.1], upper: [0.1]}
"""


@pytest.mark.parametrize("cmd", ["invariant", "safe-time", "verify"])
def test_lower_dimensional_iterate_is_reported_not_a_traceback(tmp_path, cmd):
    proc = run_cli(cmd, "--config", write(tmp_path, "flat.yaml", FLAT))
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "lower-dimensional (flat)" in proc.stdout
