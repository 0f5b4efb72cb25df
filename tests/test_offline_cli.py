"""The ``aps-offline`` command line, run as a subprocess of this interpreter.

Exit codes (cli docstring): 0 success, 2 bad input with one line on stderr naming the
problem, 3 the invariant set did not converge, 1 a check failed. Expected values are the
paper's (α = 3, X_4 = ∅) or computed here (the energy reduction from α and the horizon).

Every bad system file under ``tests/data/bad_configs/`` starts with two comment lines: a
description and ``# expect-field: <field>``, the field the one-line error must name. A third
line ``# known-bug: ...`` marks a reported library bug (strict xfail).
"""

from __future__ import annotations

import itertools
import json
import math
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, ROOT
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection

BAD = Path(__file__).resolve().parent / "data" / "bad_configs"
HORIZON = 288  # the CLI's default horizon (one day of 5-minute steps)
ALPHA_PAPER = 3
TIMEOUT_S = 180


def run_cli(*args: str, timeout: float = TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aps_offline.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT, check=False)


def assert_one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """Exit 2, nothing on stdout, exactly one line on stderr containing every needle."""
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip("\n").splitlines()
    assert len(lines) == 1, proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


# ----- reproduce on the paper's model ----------------------------------------------------
@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    proc = run_cli("reproduce", "--config", CONFIGS / "paper.yaml", "--out", out)
    results = json.loads((out / "results.json").read_text()) if proc.returncode == 0 else None
    return proc, out, results


def test_reproduce_paper_exits_0(paper_run):
    proc, _, _ = paper_run
    assert "Traceback" not in proc.stderr
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_reproduce_results_json(paper_run):
    _, _, res = paper_run
    assert res is not None
    for key in ("converged", "iterations", "facets", "vertices", "alpha", "reduction_percent",
                "invariant_set", "safe_time_table", "timings_s"):
        assert key in res, key
    assert res["converged"] is True
    assert isinstance(res["iterations"], int) and res["iterations"] >= 1
    assert res["alpha"] == ALPHA_PAPER
    expected = 100.0 * (1.0 - math.ceil(HORIZON / ALPHA_PAPER) / HORIZON)
    assert res["reduction_percent"] == pytest.approx(expected, abs=0.01)
    assert res["reduction_percent"] == pytest.approx(66.67, abs=0.01)
    assert all(isinstance(v, (int, float)) and v >= 0 for v in res["timings_s"].values())
    assert "rci_s" in res["timings_s"]


def test_reproduce_safe_time_table(paper_run):
    _, _, res = paper_run
    table = res["safe_time_table"]
    assert [row["j"] for row in table] == list(range(1, ALPHA_PAPER + 2))
    assert [row["equals_C"] for row in table] == [True] * ALPHA_PAPER + [False]
    assert [row["empty"] for row in table] == [False] * ALPHA_PAPER + [True]  # X_4 = ∅
    for row in table:
        assert 0 <= row["vertices_pass"] <= row["n_vertices"] == res["vertices"]


def test_reproduce_invariant_set(paper_run):
    """{H, h} in results.json: a bounded set inside X with the stated facet/vertex counts."""
    _, _, res = paper_run
    H = np.array(res["invariant_set"]["H"], dtype=float)
    h = np.array(res["invariant_set"]["h"], dtype=float)
    doc = yaml.safe_load((CONFIGS / "paper.yaml").read_text())
    lo, up = np.array(doc["state"]["lower"], float), np.array(doc["state"]["upper"], float)
    assert H.shape == (res["facets"], len(lo)) and h.shape == (res["facets"],)
    nrm = np.linalg.norm(H, axis=1)
    Hn, hn = H / nrm[:, None], h / nrm
    n = H.shape[1]
    cheb = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.hstack([Hn, np.ones((len(hn), 1))]),
                   b_ub=hn, bounds=[(None, None)] * n + [(0, None)], method="highs")
    assert cheb.status == 0 and cheb.x[-1] > 1.0
    V = HalfspaceIntersection(np.hstack([Hn, -hn[:, None]]), cheb.x[:n]).intersections
    uniq: list[np.ndarray] = []
    for v in V:
        if not any(np.max(np.abs(v - w)) < 1e-6 for w in uniq):
            uniq.append(v)
    assert len(uniq) == res["vertices"]
    V = np.array(uniq)
    assert np.all(V >= lo - 1e-6) and np.all(V <= up + 1e-6)
    # every row is a facet: at least n vertices on it
    assert all(np.sum(np.abs(V @ a - b) < 1e-6) >= n for a, b in zip(Hn, hn))


def test_reproduce_figures(paper_run):
    _, out, _ = paper_run
    pngs, svgs = sorted(out.glob("*.png")), sorted(out.glob("*.svg"))
    assert len(pngs) >= 2 and len(svgs) >= 2, list(out.iterdir())
    assert {p.stem for p in pngs} == {p.stem for p in svgs}
    for p in pngs:
        data = p.read_bytes()
        assert len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n", p
    for p in svgs:
        text = p.read_text()
        assert len(text) > 1000 and "<svg" in text, p


# ----- reproduce on the matrix as printed: no convergence -----------------------------------
def test_reproduce_printed_model_does_not_converge(tmp_path):
    budget = 5
    # The facet budget out of the way (the faster iteration now reaches 2000 facets before
    # 5 s), so that this test is about the time budget.
    proc = run_cli("reproduce", "--config", CONFIGS / "paper_as_printed.yaml",
                   "--time-budget", budget, "--facet-budget", 10**6, "--out", tmp_path,
                   timeout=budget + 120)
    assert "Traceback" not in proc.stderr
    assert proc.returncode == 3, proc.stdout + proc.stderr
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["converged"] is False
    assert res["alpha"] is None
    assert res["status"] == "not_converged"
    growth = res["facet_growth"]
    assert all(b >= a for a, b in itertools.pairwise(growth)) and growth[-1] > growth[0]
    assert res["timings_s"]["rci_s"] >= budget


# ----- bad system files ---------------------------------------------------------------
def _bad_files() -> list:
    params = []
    for path in sorted(BAD.glob("*.yaml")):
        head = path.read_text(errors="replace").splitlines()[:3]
        field = next(line.split(":", 1)[1].strip() for line in head
                     if line.startswith("# expect-field:"))
        bug = next((line.split(":", 1)[1].strip() for line in head
                    if line.startswith("# known-bug:")), None)
        marks = [pytest.mark.xfail(strict=True, raises=AssertionError,
                                   reason=f"library bug: {bug}")] if bug else []
        params.append(pytest.param(path, field, id=path.stem, marks=marks))
    return params


BAD_FILES = _bad_files()


@pytest.fixture(scope="module")
def bad_runs(tmp_path_factory):
    """``reproduce`` on every bad file, four at a time (interpreter start-up dominates)."""
    root = tmp_path_factory.mktemp("bad")

    def one(path: Path):
        out = root / path.stem
        return path.name, (run_cli("reproduce", "--config", path, "--out", out), out)

    with ThreadPoolExecutor(max_workers=4) as pool:
        return dict(pool.map(one, [p.values[0] for p in BAD_FILES]))


def test_bad_config_directory_is_complete():
    fields = {p.values[1] for p in BAD_FILES}
    for f in ("A", "B", "C", "E", "state", "input", "<yaml>", "<top>", "state.lower",
              "disturbance.upper", "sample_time_min"):
        assert f in fields, f


@pytest.mark.parametrize(("path", "field"), BAD_FILES)
def test_bad_config_exits_2_naming_the_field(bad_runs, path, field):
    proc, out = bad_runs[path.name]
    line = assert_one_line_error(proc, path.name)
    assert f": {field}: " in line, line
    assert proc.stdout == ""
    assert not out.exists()  # nothing written for a file that did not load


@pytest.mark.parametrize("cmd", [["invariant"], ["safe-time"], ["verify"],
                                 ["schedule", "0", "3"]])
def test_bad_config_in_every_subcommand(cmd):
    proc = run_cli(*cmd[:1], "--config", BAD / "B_wrong_rows.yaml", *cmd[1:])
    line = assert_one_line_error(proc, "B_wrong_rows.yaml")
    assert ": B: " in line


def test_missing_file(tmp_path):
    missing = tmp_path / "no_such_system.yaml"
    proc = run_cli("reproduce", "--config", missing, "--out", tmp_path / "out")
    assert_one_line_error(proc, str(missing), "<file>")


def test_directory_as_config(tmp_path):
    proc = run_cli("invariant", "--config", tmp_path)
    assert_one_line_error(proc, "<file>")


def test_binary_file_as_config(tmp_path):
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\xff\xfe\x00\x81 A: [[1]]\n")
    proc = run_cli("invariant", "--config", path)
    assert_one_line_error(proc, "binary.yaml")


def _paper_doc() -> dict:
    return yaml.safe_load((CONFIGS / "paper.yaml").read_text())


def test_no_disturbance_columns(tmp_path):
    doc = _paper_doc()
    doc["E"] = [[], [], []]
    doc["disturbance"] = {"lower": [], "upper": []}
    path = tmp_path / "no_w.yaml"
    path.write_text(yaml.safe_dump(doc))
    proc = run_cli("invariant", "--config", path)
    # Refused as bad input, naming E and the way to say "no disturbance"
    assert_one_line_error(proc, "no_w.yaml", "E:", "zero column")
    # ... which is a valid system: with W = {0} C∞ contains the paper's (W = [0, 10])
    doc["E"] = [[0.0], [0.0], [1.0]]
    doc["disturbance"] = {"lower": [0], "upper": [0]}
    zero = tmp_path / "zero_w.yaml"
    zero.write_text(yaml.safe_dump(doc))
    proc = run_cli("invariant", "--config", zero, "--json", tmp_path / "c0.json")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    c0 = json.loads((tmp_path / "c0.json").read_text())
    proc = run_cli("invariant", "--config", CONFIGS / "paper.yaml", "--json", tmp_path / "c.json")
    c = json.loads((tmp_path / "c.json").read_text())
    (H0, h0, V0), (H1, h1, V1) = _vertices(c0["H"], c0["h"]), _vertices(c["H"], c["h"])
    assert np.all(V1 @ H0.T <= h0 + 1e-6)  # the paper's C∞ inside the one without W
    assert np.any(V0 @ H1.T > h1 + 1e-3)  # and strictly smaller


def _vertices(H: list, h: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalized rows and the vertices (Qhull from the Chebyshev centre, by scipy's HiGHS)
    of ``{x : H x <= h}``, independently of aps_offline."""
    H, h = np.asarray(H, float), np.asarray(h, float)
    nrm = np.linalg.norm(H, axis=1)
    Hn, hn = H / nrm[:, None], h / nrm
    n = H.shape[1]
    cheb = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.hstack([Hn, np.ones((len(hn), 1))]),
                   b_ub=hn, bounds=[(None, None)] * n + [(0, None)], method="highs")
    assert cheb.status == 0 and cheb.x[-1] > 0
    return Hn, hn, HalfspaceIntersection(np.hstack([Hn, -hn[:, None]]),
                                         cheb.x[:n]).intersections


def test_disturbance_channel_fixed_at_zero(tmp_path):
    doc = _paper_doc()
    doc["E"] = [[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]
    doc["disturbance"] = {"lower": [0, 0], "upper": [10, 0]}  # second channel unused
    path = tmp_path / "flat_w.yaml"
    path.write_text(yaml.safe_dump(doc))
    proc = run_cli("invariant", "--config", path)
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    # the same system as paper.yaml, since the second channel is always 0
    assert proc.returncode == 0, proc.stdout + proc.stderr


# ----- schedule ---------------------------------------------------------------------------
def _extended(prefix: list[int], horizon: int) -> list[int]:
    """The prefix, then its gaps repeated cyclically, below the horizon (cli's documented
    meaning of Λ = {0, 2, 4, 7, 10, ...})."""
    s, g = list(prefix), [b - a for a, b in itertools.pairwise(prefix)]
    i = 0
    while s[-1] + g[i % len(g)] < horizon:
        s.append(s[-1] + g[i % len(g)])
        i += 1
    return [x for x in s if x < horizon]


@pytest.mark.parametrize("steps", [[0, 2, 4, 7, 10], [0, 3, 6, 9, 12]])
def test_schedule_valid(steps):
    proc = run_cli("schedule", "--alpha", ALPHA_PAPER, *steps)
    assert "Traceback" not in proc.stderr
    assert proc.returncode == 0, proc.stderr
    full = _extended(steps, HORIZON)
    assert max(b - a for a, b in itertools.pairwise(full)) <= ALPHA_PAPER
    assert f"{len(full)} transmissions" in proc.stdout, proc.stdout
    reduction = 100.0 * (1.0 - len(full) / HORIZON)
    assert f"{reduction:.2f} %" in proc.stdout, proc.stdout


def test_schedule_every_alpha_is_two_thirds_fewer():
    proc = run_cli("schedule", "--alpha", ALPHA_PAPER, 0, 3)
    assert proc.returncode == 0
    assert f"{math.ceil(HORIZON / 3)} transmissions" in proc.stdout
    assert "66.67 %" in proc.stdout


def test_schedule_gap_too_long():
    proc = run_cli("schedule", "--alpha", ALPHA_PAPER, 0, 3, 7)
    line = assert_one_line_error(proc)
    assert re.search(r"\bgap\b.*\b4\b", line), line
    assert "3" in line and "7" in line


@pytest.mark.parametrize("steps", [[1, 3], [0, 0, 3], [0, 3, 2]])
def test_schedule_invalid(steps):
    proc = run_cli("schedule", "--alpha", ALPHA_PAPER, *steps)
    assert_one_line_error(proc)


def test_console_script_next_to_interpreter():
    script = Path(sys.executable).parent / "aps-offline"
    assert script.exists(), script
    proc = subprocess.run([str(script), "schedule", "--alpha", "3", "0", "3", "6"],
                          capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    assert proc.returncode == 0, proc.stderr
