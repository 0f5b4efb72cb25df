"""Do ``aps-offline``'s time budgets hold? Wall time of the real CLI against its budget.

Usage::

    .venv/bin/python bench/bench_budgets.py [--json] [--budget S]

Cases (each one run of ``python -m aps_offline.cli reproduce`` as a subprocess):

* ``printed_default``: ``paper_as_printed.yaml`` with the default budgets (the facet budget,
  2000, ends the diverging iteration first);
* ``printed_time``: the same with ``--facet-budget 1000000``, so only ``--time-budget S``
  (default 60) can stop it: the issue-12 case that used to end after 108 s;
* ``two_state_cross_check``: a stable 2-state chain with a small W and ``--j-max 40``: C∞ and
  α take well under a second, the projection cross-check is stopped by the budget.

Printed per case: the wall time of the whole process (start-up included), the budget, the
bound ``1.1 * budget + 1`` s that issue 12 asks for (per budgeted step: the Pre-set
iteration, each safe-time method; for the two-state case the bound is for the cross-check
step, reported by the CLI as ``timings_s.alpha_projection_s``), and whether it holds.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TWO_STATE = """name: two_state_chain
A: [[0.5, 0.0], [0.5, 0.5]]
B: [[1.0], [0.0]]
E: [[0.0], [1.0]]
C: [[0, 1]]
state:       {lower: [-30, -30], upper: [30, 30]}
input:       {lower: [-10], upper: [10]}
disturbance: {lower: [0], upper: [0.1]}
"""


def run(args: list[str], out: Path) -> tuple[float, int, dict]:
    """Wall time, exit code and results.json of one ``reproduce`` run."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "aps_offline.cli", "reproduce", *args,
                           "--out", str(out)], capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    res = json.loads((out / "results.json").read_text()) if (out / "results.json").exists() else {}
    return wall, proc.returncode, res


def main(argv: list[str] | None = None) -> int:
    """Run the cases and print (or emit as JSON) the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--budget", type=float, default=60.0, help="--time-budget for the CLI")
    a = ap.parse_args(argv)
    b = a.budget
    printed = str(REPO / "offline" / "configs" / "paper_as_printed.yaml")
    out: dict = {"budget_s": b, "bound_s": 1.1 * b + 1}
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        two = t / "two.yaml"
        two.write_text(TWO_STATE)
        cases = {
            "printed_default": ([ "--config", printed], "rci_s"),
            "printed_time": (["--config", printed, "--time-budget", f"{b:g}",
                              "--facet-budget", "1000000"], "rci_s"),
            "two_state_cross_check": (["--config", str(two), "--j-max", "40",
                                       "--time-budget", f"{b:g}"], "alpha_projection_s"),
        }
        for name, (args, step) in cases.items():
            print(f"{name} ...", file=sys.stderr, flush=True)
            wall, rc, res = run(args, t / name)
            step_s = res.get("timings_s", {}).get(step)
            out[name] = {
                "exit_code": rc, "wall_s": wall, "step": step, "step_s": step_s,
                "status": res.get("status"), "alpha": res.get("alpha"),
                "alpha_capped": res.get("alpha_capped"),
                "cross_checked_up_to_j": res.get("cross_checked_up_to_j"),
                "facet_growth_tail": (res.get("facet_growth") or [])[-3:],
                "step_within_bound": None if step_s is None else bool(step_s <= 1.1 * b + 1),
            }
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"budget {b:g} s, bound 1.1 * budget + 1 = {1.1 * b + 1:g} s")
        for name, r in out.items():
            if isinstance(r, dict):
                print(f"{name:24} exit {r['exit_code']}  wall {r['wall_s']:.2f} s  "
                      f"{r['step']} {r['step_s']}  within bound: {r['step_within_bound']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
