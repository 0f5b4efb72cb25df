"""``aps-design``: per-patient identification and clinical robust design on simglucose.

``aps-design identify --patient NAME|all --out designs/`` runs each patient's experiments
(:mod:`aps_design.design`), fits the models, computes C∞ and α with aps-offline and writes one
system file per patient (``designs/<patient>.yaml``: loadable by ``aps-offline`` and the
controller; it records the simglucose version, the experiments, the fit quality and the
coverage of W), then ``designs/summary.md`` and ``summary.json`` (NRMSE, α, facets, vertices,
W and its coverage, times). ``aps-design table --designs designs/`` renders ``summary.md`` again from ``summary.json``.
Deterministic: the same command writes the same files (up to the recorded timings).
Exit codes: 0 ok, 2 bad input, 3 a patient without a design.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import yaml

from .design import ALPHA_CAP, BAND_MG_DL, design_sets, identify_patient

COLUMNS = ("patient", "gb_mg_dl", "K", "p1", "p2", "nrmse_insulin_day", "nrmse_validation_day",
           "w_lo", "w_hi", "coverage", "alpha", "facets", "vertices", "design_ms", "status")


def file_name(patient: str) -> str:
    """``adolescent#001`` -> ``adolescent001.yaml``."""
    return patient.replace("#", "") + ".yaml"


def _one(patient: str, seed: int, days: int, band: tuple[float, float],
         multiple: float) -> dict:
    ident = identify_patient(patient, seed, days)
    des = design_sets(ident, band, multiple)
    im, mm = ident["insulin"], ident["meal"]
    from .design import _versions, first_order

    pe, ke = first_order(im)
    doc = dict(des.doc)
    doc["patient"] = {
        "name": patient, "gb_mg_dl": ident["gb_mg_dl"],
        "basal_u_per_h": ident["info"]["basal_u_per_min"] * 60.0,
        "cr_g_per_u": ident["info"]["cr_g_per_u"], "cf_mg_dl_per_u": ident["info"]["cf_mg_dl_per_u"],
        "tdi_u_per_day": ident["info"]["tdi_u_per_day"], "pump": "Insulet",
        "max_basal_multiple": multiple}
    doc["identified"] = {
        "insulin": {"K": im.K, "p1": im.p1, "p2": im.p2, "input": "U/h above basal",
                    "steady_state_gain_mg_dl_per_u_per_h": im.steady_state_gain()},
        "meal": {"Km": mm.Km, "q1": mm.q1, "q2": mm.q2, "d": mm.d, "input": "g per step"},
        "first_order": {"pe": pe, "ke": ke},
        "nrmse": ident["nrmse"]}
    doc["design"] = {"band_mg_dl": list(band), "coverage": des.coverage, "alpha": des.alpha,
                     "alpha_cap": ALPHA_CAP, "facets": des.facets, "vertices": des.vertices,
                     "status": des.status,
                     "state": "z = (e, r): e insulin effect of temp basal, r = CGM - Gb - e"}
    doc["experiments"] = ident["experiments"]
    doc["versions"] = _versions()
    row = {"patient": patient, "gb_mg_dl": ident["gb_mg_dl"], "K": im.K, "p1": im.p1,
           "p2": im.p2, "nrmse_insulin_day": ident["nrmse"]["insulin_day_fit"],
           "nrmse_validation_day": ident["nrmse"]["validation_day"],
           "w_lo": des.doc["disturbance"]["lower"][0], "w_hi": des.doc["disturbance"]["upper"][0],
           "coverage": des.coverage, "alpha": des.alpha, "facets": des.facets,
           "vertices": des.vertices, "design_ms": des.design_s * 1e3, "status": des.status,
           "identify_s": ident["identify_s"]}
    return {"doc": doc, "row": row}


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def table_md(rows: list[dict], meta: dict) -> str:
    """The summary table in Markdown."""
    import numpy as np

    lines = [f"# Per-patient designs ({len(rows)} patients)", "",
             (f"Band {meta['band']} mg/dL, W = central coverage quantile interval of the "
              f"residual (lowered until C∞ is non-empty and basal admissible), α capped at "
              f"{ALPHA_CAP} steps, pump Insulet, temp basal <= {meta['max_basal_multiple']:g} x "
              "basal. NRMSE = ||y - ŷ|| / ||y - mean y|| on BG (insulin day: fit; validation "
              "day: a different day with bolused meals and temp basals)."), "",
             "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |")
    nv = [r["nrmse_validation_day"] for r in rows]
    lines += ["", (f"Median NRMSE validation day {np.median(nv):.3f} (range {min(nv):.3f}–"
                   f"{max(nv):.3f}); coverage 0.99 for "
                   f"{sum(r['coverage'] >= 0.99 for r in rows)} of {len(rows)} patients; α = "
                   f"{sorted({r['alpha'] for r in rows})}; design time "
                   f"(C∞ + α) total {sum(r['design_ms'] for r in rows) / 1e3:.2f} s."), "",
              f"Reproduce: `{meta['command']}`", ""]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The ``aps-design`` argument parser."""
    p = argparse.ArgumentParser(prog="aps-design", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    ide = sub.add_parser("identify", help="experiments, fits and designs, one file per patient")
    ide.add_argument("--patient", default="all", help="NAME, a comma list, a group or all")
    ide.add_argument("--out", default="designs", help="output directory")
    ide.add_argument("--seed", type=int, default=1000, help="seed of the residual experiment")
    ide.add_argument("--residual-days", type=int, default=5)
    ide.add_argument("--band", default=f"{BAND_MG_DL[0]:g},{BAND_MG_DL[1]:g}",
                     help="glucose band of X in mg/dL: LOW,HIGH")
    ide.add_argument("--max-basal-multiple", type=float, default=4.0)
    ide.add_argument("--workers", type=int, default=2)
    ide.add_argument("--quiet", action="store_true")
    tab = sub.add_parser("table", help="render and print summary.md from summary.json")
    tab.add_argument("--designs", default="designs")
    return p


def _table(designs: Path) -> int:
    """``aps-design table``: summary.md from summary.json; a file that is not one written
    by ``aps-design identify`` is one line, exit 2."""
    f = designs / "summary.json"
    if not f.is_file():
        print(f"aps-design: error: no {f} (run aps-design identify first)", file=sys.stderr)
        return 2
    try:
        doc = json.loads(f.read_bytes()[:16 * 2**20])
        text = table_md(doc["rows"], doc["meta"])
    except (ValueError, KeyError, TypeError, IndexError, AttributeError) as exc:
        print(f"aps-design: error: {f}: not a summary.json written by aps-design identify "
              f"({type(exc).__name__})", file=sys.stderr)
        return 2
    try:
        (designs / "summary.md").write_text(text)
    except OSError as exc:
        print(f"aps-design: error: cannot write {designs / 'summary.md'} ({exc.strerror})",
              file=sys.stderr)
        return 2
    print(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aps-design``."""
    from aps_plant.patient import select_patients

    args = build_parser().parse_args(argv)
    if args.cmd == "table":
        return _table(Path(args.designs))
    try:
        sel = select_patients(args.patient, "--patient")
    except ValueError as exc:
        print(f"aps-design: error: {exc}", file=sys.stderr)
        return 2
    try:
        lo, hi = (float(v) for v in args.band.split(","))
        if not 0 < lo < hi:
            raise ValueError
    except ValueError:
        print(f"aps-design: error: --band: expected LOW,HIGH with 0 < LOW < HIGH, got "
              f"{args.band!r}", file=sys.stderr)
        return 2
    if not (1 <= args.residual_days <= 365 and 1 <= args.workers <= 256
            and 1 <= args.max_basal_multiple <= 100 and 0 <= args.seed <= 2**32 - 1
            and hi <= 1000):
        print("aps-design: error: --residual-days must be in [1, 365], --workers in [1, 256], "
              "--max-basal-multiple in [1, 100], --seed in [0, 4294967295], --band HIGH <= 1000",
              file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=len(sel), desc="patients", unit="patient", file=sys.stderr)
    results: dict[str, dict] = {}
    with ProcessPoolExecutor(max_workers=min(args.workers, len(sel))) as ex:
        futs = {n: ex.submit(_one, n, args.seed, args.residual_days, (lo, hi),
                             args.max_basal_multiple) for n in sel}
        for n, f in futs.items():
            results[n] = f.result()
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    rows = [results[n]["row"] for n in sel]
    for n in sel:
        (out / file_name(n)).write_text(
            "# Written by aps-design identify (do not edit): the robust system of one patient\n"
            "# in aps-offline's schema, plus what the controller and the study need.\n"
            + yaml.safe_dump(results[n]["doc"], sort_keys=False, width=100))
    meta = {"command": "aps-design " + " ".join(argv if argv is not None else sys.argv[1:]),
            "band": [lo, hi], "max_basal_multiple": args.max_basal_multiple,
            "seed": args.seed, "residual_days": args.residual_days,
            "wall_s": round(time.monotonic() - t0, 2)}
    (out / "summary.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    (out / "summary.md").write_text(table_md(rows, meta))
    bad = [r["patient"] for r in rows if not r["status"].startswith("ok")]
    print(f"{len(rows)} patients in {meta['wall_s']:.1f} s; design files in {out}/; "
          f"table {out / 'summary.md'}" + (f"; no design for {', '.join(bad)}" if bad else ""))
    return 3 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
