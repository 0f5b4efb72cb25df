"""Calibration of the bolus limits (issue 19, aps_common.insulin): how close genuine runs come.

For every patient design in ``designs/``, the in-process clinical loop (``aps-study``'s
``run_one``: no ROS) runs ``--days`` of ``scenarios/patient_week.yaml`` under ``--policy``
with meals announced (and, with ``--unannounced``, without), and this script records the
largest bolus and the largest insulin on board right after a bolus (the bolus calculator's
own count), both as fractions of the patient's TDI, with the limits switched off (what the
genuine runs ask for). It prints the worst patient and the margins to the limits
``MAX_BOLUS_TDI`` and ``MAX_IOB_TDI`` (a limit is only safe to ship if no genuine dose
reaches it), and counts the boluses the limits would have cut (0 expected).

    .venv/bin/python bench/bench_bolus_limits.py [--days 7] [--policy self-triggered]
        [--unannounced] [--json bench/results/bolus_limits.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def measure(days: float, policy: str, announce: bool) -> dict:
    """Per patient: TDI, largest bolus and largest insulin on board after a bolus [U]."""
    import aps_controller.clinical_loop as cl
    from aps_common.insulin import TOL_U
    from aps_plant.patient import load_patient_scenario
    from aps_study.clinical import run_one

    rows: dict[str, dict] = {}
    limit = cl.ClinicalLoop.limit_bolus

    def recording(self, units: float) -> float:
        """The limits switched off: what a genuine run asks for, counted if it would cut."""
        r = rows.setdefault(self.des.patient, {"tdi_u_per_day": self.des.tdi_u_per_day,
                                               "max_bolus_u": 0.0, "max_iob_after_u": 0.0,
                                               "limited": 0})
        if units > 0:
            r["max_bolus_u"] = max(r["max_bolus_u"], units)
            r["max_iob_after_u"] = max(r["max_iob_after_u"], self.calc.iob() + units)
            r["limited"] += self.limits.allowed(units, self.calc.iob()) < units - TOL_U
        return units

    scenario = ROOT / "scenarios" / "patient_week.yaml"
    seed = load_patient_scenario(scenario).seed
    cl.ClinicalLoop.limit_bolus = recording
    try:
        for i, f in enumerate(sorted((ROOT / "designs").glob("*.yaml"))):
            print(f"[{i + 1}/30] {f.stem}", file=sys.stderr, flush=True)
            run_one(str(f), str(scenario), policy, round(288 * days), seed, announce)
    finally:
        cl.ClinicalLoop.limit_bolus = limit
    for r in rows.values():
        r["bolus_tdi"] = r["max_bolus_u"] / r["tdi_u_per_day"]
        r["iob_tdi"] = r["max_iob_after_u"] / r["tdi_u_per_day"]
    return rows


def main(argv: list[str] | None = None) -> int:
    from aps_common.insulin import MAX_BOLUS_TDI, MAX_IOB_TDI

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--days", type=float, default=7.0)
    p.add_argument("--policy", default="self-triggered")
    p.add_argument("--unannounced", action="store_true", help="also without announcements")
    p.add_argument("--json", type=Path, help="write the figures to this file")
    args = p.parse_args(argv)
    out = {"days": args.days, "policy": args.policy, "max_bolus_tdi": MAX_BOLUS_TDI,
           "max_iob_tdi": MAX_IOB_TDI, "modes": {}}
    for announce in (True, False) if args.unannounced else (True,):
        mode = "announced" if announce else "unannounced"
        rows = measure(args.days, args.policy, announce)
        worst_b = max(rows, key=lambda k: rows[k]["bolus_tdi"])
        worst_i = max(rows, key=lambda k: rows[k]["iob_tdi"])
        m = {"worst_bolus_patient": worst_b, "worst_bolus_tdi": rows[worst_b]["bolus_tdi"],
             "worst_iob_patient": worst_i, "worst_iob_tdi": rows[worst_i]["iob_tdi"],
             "boluses_limited": sum(r["limited"] for r in rows.values()), "patients": rows}
        out["modes"][mode] = m
        print(f"{mode}: largest bolus {m['worst_bolus_tdi']:.3f} TDI ({worst_b}; limit "
              f"{MAX_BOLUS_TDI:.2f}, margin x{MAX_BOLUS_TDI / m['worst_bolus_tdi']:.2f}); "
              f"largest IOB after a bolus {m['worst_iob_tdi']:.3f} TDI ({worst_i}; ceiling "
              f"{MAX_IOB_TDI:.2f}, margin x{MAX_IOB_TDI / m['worst_iob_tdi']:.2f}); "
              f"boluses limited {m['boluses_limited']}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
