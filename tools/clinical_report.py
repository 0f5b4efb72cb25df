"""Write docs/clinical_results.md from the committed result files (no number typed by hand).

Reads ``designs/summary.json`` (aps-design identify), ``results/clinical/announced/study.json``
and ``results/clinical/unannounced/study.json`` (aps-study) and writes the headline tables and
the issue's targets with the measured figure and met / not met.

    .venv/bin/python tools/clinical_report.py        # part of `make study`
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from aps_study.paired import table as paired_table

ROOT = Path(__file__).resolve().parents[1]
COLS = (("tir_70_180_pct", "TIR 70-180 %"), ("below_70_pct", "< 70 %"),
        ("below_54_pct", "< 54 %"), ("above_180_pct", "> 180 %"), ("above_250_pct", "> 250 %"),
        ("cv_pct", "CV %"), ("mean_bg_mg_dl", "mean BG"), ("transmissions", "transmissions"),
        ("reduction_pct", "fewer tx %"), ("outside_cinf_steps", "outside C∞"),
        ("residual_exit_steps", "w ∉ W"), ("outside_unexplained_steps", "outside, w ∈ W"),
        ("insulin_u_per_day", "insulin U/day"))


def _load(p: Path) -> dict | None:
    return json.loads(p.read_text()) if p.is_file() else None


def _table(st: dict) -> list[str]:
    pols = st["meta"]["policies"]
    med = st["medians"]
    out = ["| policy | " + " | ".join(h for _, h in COLS) + " |", "|---|" + "---|" * len(COLS)]
    for p in pols:
        out.append(f"| {p} | " + " | ".join(f"{med[p][c]:.2f}" if c.endswith("pct") and
                                            "below" in c else f"{med[p][c]:.1f}"
                                            for c, _ in COLS) + " |")
    for base in ("periodic", "bb"):
        pr = st["paired"].get(base) or {}
        if not pr:
            continue
        out += ["", (f"Paired with {base} (median over patients of policy − {base}; patients "
                "worse / better):"), "", *paired_table(pr, 2, " ({worse} / {better})")]
    m = st["meta"]
    w = m["worker_time_s"]
    tot = sum(w.values())
    dm = m["decision_ms"]
    out += ["", "Where the worker time goes: " + ", ".join(
        f"{k.replace('_s', '')} {100 * v / tot:.1f} %" for k, v in w.items())
        + f" ({tot / m['patient_days']:.2f} worker-s per patient-day); decision CPU time "
        f"median {dm.get('cpu_median', float('nan')):.3f} ms, p99 "
        f"{dm.get('cpu_p99', float('nan')):.3f} ms (load average at the end "
        f"{dm.get('load_average', float('nan')):.1f} on {m['cpu_count']} cores)."]
    out += ["", (f"{m['n_patients']} patients x {m['days']:g} days, seed {m['seed']}, "
            f"{m['patient_days']:g} patient-days in {m['wall_s']:.0f} s "
            f"({m['patient_days_per_min']:.1f} patient-days/min, {m['workers']} workers); "
            f"decision latency median {m['decision_ms']['median']:.3f} ms, p99 "
            f"{m['decision_ms']['p99']:.3f} ms. Command: `{m['command']}`.")]
    return out


def _targets(st: dict, unannounced: bool = False) -> list[str]:
    rows = st["rows"]
    med = st["medians"]
    by = {(r["patient"], r["policy"]): r for r in rows}
    pats = sorted({r["patient"] for r in rows})
    s, bb, per = med.get("self-triggered"), med.get("bb"), med.get("periodic")
    out = ["| target | measured | met |", "|---|---|---|"]

    def t(name: str, val: str, ok: bool) -> None:
        out.append(f"| {name} | {val} | {'met' if ok else 'NOT met'} |")

    if s is None:
        return out
    worst = max(by[(p, "self-triggered")]["below_54_pct"] for p in pats)
    if unannounced:  # the aim for meals the patient does not announce
        t("(aim, unannounced) self-triggered median TIR >= 70 %",
          f"{s['tir_70_180_pct']:.1f} %", s["tir_70_180_pct"] >= 70)
        t("(aim, unannounced) time < 54 <= 1 % (median and every patient)",
          f"median {s['below_54_pct']:.2f} %, max {worst:.2f} %",
          s["below_54_pct"] <= 1 and worst <= 1)
    t("self-triggered median TIR >= 85 %", f"{s['tir_70_180_pct']:.1f} %",
      s["tir_70_180_pct"] >= 85)
    if bb is not None:
        d = s["tir_70_180_pct"] - bb["tir_70_180_pct"]
        t("within 2 points of bb", f"{d:+.1f} points (bb {bb['tir_70_180_pct']:.1f} %)",
          d >= -2)
    t("median time < 70 <= 1 %", f"{s['below_70_pct']:.2f} %", s["below_70_pct"] <= 1)
    t("median time < 54 <= 0.2 %", f"{s['below_54_pct']:.2f} %", s["below_54_pct"] <= 0.2)
    t("time < 54 <= 1 % for every patient", f"max {worst:.2f} %", worst <= 1)
    if per is not None:
        red = 100 * (1 - s["transmissions"] / per["transmissions"])
        t("transmissions >= 50 % fewer than periodic", f"{red:.1f} % fewer (median counts)",
          red >= 50)
        d = float(np.median([by[(p, "self-triggered")]["tir_70_180_pct"]
                             - by[(p, "periodic")]["tir_70_180_pct"] for p in pats]))
        t("paired TIR (self-triggered − periodic) >= −1 point", f"{d:+.2f}", d >= -1)
    steps = st["meta"]["days"] * 288
    ex = [100 * by[(p, "self-triggered")]["residual_exit_steps"] / steps for p in pats]
    out.append(f"| (report) residual outside W, self-triggered | median {np.median(ex):.2f} % "
               f"of steps (range {min(ex):.2f}-{max(ex):.2f} %) | - |")
    unex = sum(by[(p, "self-triggered")]["outside_unexplained_steps"] for p in pats)
    t("outside C∞ only after w ∉ W", f"{unex} steps outside with w ∈ W (all patients)", unex == 0)
    m = st["meta"]
    t("throughput >= 130 patient-days/min", f"{m['patient_days_per_min']:.1f}",
      m["patient_days_per_min"] >= 130)
    t("decision p99 <= 2 ms (wall clock, all policies)", f"{m['decision_ms']['p99']:.3f} ms",
      m["decision_ms"]["p99"] <= 2)
    if "cpu_p99" in m["decision_ms"]:
        t("decision p99 <= 2 ms (thread CPU time, all policies)",
          f"{m['decision_ms']['cpu_p99']:.3f} ms", m["decision_ms"]["cpu_p99"] <= 2)
    return out


def _pareto(st: dict, designs: dict | None) -> list[str]:
    """Issue 21: the Pareto table, the fixed-K dominance, gap histograms, W's coverage on the
    study's (held-out) days, α per patient, and the issue's targets."""
    from aps_study.pareto import markdown

    rows, m = st["rows"], st["meta"]
    by = {(r["patient"], r["policy"]): r for r in rows}
    pats = sorted({r["patient"] for r in rows})
    pols = m["policies"]
    steps = m["days"] * 288
    L = [(f"{m['n_patients']} patients x {m['days']:g} days, seed {m['seed']}; command "
          f"`{m['command']}` ({m['patient_days']:g} patient-days in {m['wall_s']:.0f} s at load "
          f"{m['decision_ms']['load_average']:.0f}). Medians over patients; detection delays "
          "over the patients with a detected low. Figure: "
          "[fig_pareto.png](../results/clinical/pareto/fig_pareto.png)."), ""]
    L += markdown(st["pareto"]) + ["", ("Gaps between transmissions [steps: count] over all "
                                        "patients:"), "", "| policy | gaps |", "|---|---|"]
    for pol in pols:
        h = st["gap_histogram"].get(pol, {})
        L.append(f"| {pol} | " + ", ".join(f"{k}: {v}" for k, v in h.items()) + " |")
    cov = {p: 100 * (1 - by[(p, "periodic")]["residual_exit_steps"] / steps) for p in pats
           if (p, "periodic") in by}
    L += ["", ("Coverage of W on the study's days (held out from the residual experiment "
               "that fitted W; periodic runs, % of steps with w in W) and α per patient "
               "(design file, capped at `design.alpha_cap`):"), "",
          "| patient | coverage % (design) | coverage % (held-out days) | α |", "|---|---|---|---|"]
    des = {r["patient"]: r for r in (designs or {}).get("rows", [])}
    for p in pats:
        d = des.get(p, {})
        L.append(f"| {p} | {100 * d.get('coverage', float('nan')):.0f} | "
                 f"{cov.get(p, float('nan')):.1f} | {d.get('alpha', '-')} |")
    out = ["", "Targets of issue 21 on this study:", "", "| target | measured | met |",
           "|---|---|---|"]

    def t(name: str, val: str, ok: bool | None) -> None:
        out.append(f"| {name} | {val} | {'-' if ok is None else 'met' if ok else 'NOT met'} |")

    for pol, d in st["pareto"]["dominance"].items():
        need = -(-2 * d["patients"] // 3)
        t(f"{pol} dominates the fixed-K curve (cohort; >= 2/3 of patients)",
          f"cohort {'yes' if d['cohort_dominates'] else 'no'}; {d['patients_dominating']} of "
          f"{d['patients']}", d["cohort_dominates"] and d["patients_dominating"] >= need)
    for pol in [q for q in pols if q in st["pareto"]["dominance"]]:
        tx = float(np.median([by[(p, pol)]["transmissions_per_day"] for p in pats]))
        dt = float(np.median([by[(p, pol)]["tir_70_180_pct"] - by[(p, "periodic")]
                              ["tir_70_180_pct"] for p in pats]))
        dl = float(np.median([by[(p, pol)]["below_70_pct"] - by[(p, "periodic")]
                              ["below_70_pct"] for p in pats]))
        t(f"{pol}: <= 24 tx/day, paired TIR >= -0.5, paired < 70 <= +0.2",
          f"{tx:.1f}/day, {dt:+.2f}, {dl:+.2f}", tx <= 24 and dt >= -0.5 and dl <= 0.2)
        late = [by[(p, pol)]["detection_delay_max_min"] - by[(p, "periodic")]
                ["detection_delay_max_min"] for p in pats
                if by[(p, pol)]["detection_delay_max_min"] is not None
                and by[(p, "periodic")]["detection_delay_max_min"] is not None]
        und = sum(by[(p, pol)]["undetected_lows"] for p in pats)
        und_p = sum(by[(p, "periodic")]["undetected_lows"] for p in pats)
        t(f"{pol}: max detection delay <= periodic's + 10 min (per patient)",
          (f"worst {max(late):+.0f} min over {len(late)} patients with lows" if late
           else "no patient with detected lows under both") + f"; {und} lows undetected (periodic {und_p})",
          (max(late) <= 10 if late else None))
        ex = sum(by[(p, pol)]["unguarded_band_exits"] for p in pats)
        t(f"{pol}: 0 steps with BG out of band and no transmission within one step",
          f"{ex} steps (all patients)", ex == 0)
    c = list(cov.values())
    t("coverage of W >= 99 % on held-out days", f"median {np.median(c):.1f} % "
      f"(range {min(c):.1f}-{max(c):.1f} %)", min(c) >= 99)
    al = [r["alpha"] for r in (designs or {}).get("rows", [])]
    if al:
        t("α differs across patients", f"{min(al)}-{max(al)} steps", max(al) > min(al))
        from aps_design.design import ALPHA_CAP

        caps = [r for r in designs["rows"] if r["alpha"] >= ALPHA_CAP]
        t("α uncapped (`aps-offline safe-time --j-max 20`) for >= 25 of 30",
          f"{len(caps)} of {len(al)} designs have α at the cap ({ALPHA_CAP}): X_j = C∞ there",
          len(al) - len(caps) >= 25)
    return L + out

#: The international consensus's per-patient targets (Battelino et al. 2019, adults with type 1
#: diabetes): (row key, comparison, limit, label).
CONSENSUS = (("tir_70_180_pct", ">", 70.0, "TIR > 70 %"), ("below_70_pct", "<", 4.0, "< 70 < 4 %"),
             ("below_54_pct", "<", 1.0, "< 54 < 1 %"), ("above_180_pct", "<", 25.0,
                                                        "> 180 < 25 %"),
             ("above_250_pct", "<", 5.0, "> 250 < 5 %"), ("cv_pct", "<=", 36.0, "CV <= 36 %"))


def _meets(r: dict, key: str, op: str, lim: float) -> bool:
    v = r[key]
    return v > lim if op == ">" else v < lim if op == "<" else v <= lim


def consensus_table(studies: list[tuple[str, dict]]) -> list[str]:
    """Patients meeting each consensus target, per policy of each study (label, study)."""
    out = ["| study | policy | patients | " + " | ".join(c[3] for c in CONSENSUS)
           + " | all six | min TIR % | max < 70 % | max < 54 % |",
           "|---|---|---|" + "---|" * (len(CONSENSUS) + 4)]
    for label, st in studies:
        for pol in st["meta"]["policies"]:
            rows = [r for r in st["rows"] if r["policy"] == pol]
            if not rows:
                continue
            n = [sum(_meets(r, *c[:3]) for r in rows) for c in CONSENSUS]
            both = sum(all(_meets(r, *c[:3]) for c in CONSENSUS) for r in rows)
            out.append(f"| {label} | {pol} | {len(rows)} | " + " | ".join(map(str, n))
                       + f" | {both} | {min(r['tir_70_180_pct'] for r in rows):.1f} | "
                       f"{max(r['below_70_pct'] for r in rows):.2f} | "
                       f"{max(r['below_54_pct'] for r in rows):.2f} |")
    return out


def _rows(st: dict, pol: str) -> dict[str, dict]:
    return {r["patient"]: r for r in st["rows"] if r["policy"] == pol}


def _same_days(a: dict, b: dict) -> bool:
    keys = ("seed", "days", "announce", "scenario", "designs")
    return all(a["meta"].get(k) == b["meta"].get(k) for k in keys)


def oref_comparison(ours: dict, oref: dict, unannounced: bool) -> list[str]:
    """Self-triggered against oref1 on the same patients and days (paired over patients)."""
    if not _same_days(ours, oref):
        raise SystemExit("clinical_report: the oref and our study files differ in seed, days, "
                         "scenario, designs or announce: no paired comparison")
    st, o1 = _rows(ours, "self-triggered"), _rows(oref, "oref1")
    pats = sorted(set(st) & set(o1))
    out = [("| quantity | self-triggered | oref1 | paired median (ours − oref1), patients "
           "worse / better |"), "|---|---|---|---|"]
    worse = {"tir_70_180_pct": -1, "below_70_pct": 1, "below_54_pct": 1, "above_180_pct": 1,
             "above_250_pct": 1, "cv_pct": 1}
    for key, name in (("tir_70_180_pct", "TIR 70-180 %"), ("below_70_pct", "< 70 %"),
                      ("below_54_pct", "< 54 %"), ("above_180_pct", "> 180 %"),
                      ("above_250_pct", "> 250 %"), ("cv_pct", "CV %"),
                      ("insulin_u_per_day", "insulin U/day"), ("transmissions", "transmissions")):
        d = np.array([st[p][key] - o1[p][key] for p in pats])
        wb = ""
        if key in worse:
            wb = f" ({int(np.sum(worse[key] * d > 0))} / {int(np.sum(worse[key] * d < 0))})"
        out.append(f"| {name} | {np.median([st[p][key] for p in pats]):.2f} | "
                   f"{np.median([o1[p][key] for p in pats]):.2f} | {np.median(d):+.2f}{wb} |")
    dt = float(np.median([st[p]["tir_70_180_pct"] - o1[p]["tir_70_180_pct"] for p in pats]))
    m70 = (float(np.median([st[p]["below_70_pct"] for p in pats])),
           float(np.median([o1[p]["below_70_pct"] for p in pats])))
    red = float(np.median([100 * (1 - st[p]["transmissions"] / o1[p]["transmissions"])
                           for p in pats]))
    out += ["", f"Targets, over the {len(pats)} paired patients:", "",
            "| target | measured | met |", "|---|---|---|"]

    def t(name: str, val: str, ok: bool) -> None:
        out.append(f"| {name} | {val} | {'met' if ok else 'NOT met'} |")

    if unannounced:
        mt = (float(np.median([st[p]["tir_70_180_pct"] for p in pats])),
              float(np.median([o1[p]["tir_70_180_pct"] for p in pats])))
        t(f"self-triggered median TIR >= 70 % (the {len(pats)} paired patients only; the "
          "cohort's is in the unannounced table above)", f"{mt[0]:.1f} %", mt[0] >= 70)
        t("self-triggered median TIR >= oref1's - 1 point",
          f"{mt[0]:.1f} % vs {mt[1]:.1f} %", mt[0] >= mt[1] - 1)
    else:
        t("paired TIR (self-triggered − oref1) >= −1 point", f"{dt:+.2f}", dt >= -1)
        t("median time < 70: self-triggered <= oref1", f"{m70[0]:.2f} % vs {m70[1]:.2f} %",
          m70[0] <= m70[1])
        t(">= 90 % fewer transmissions than oref1 (5-min CGM)",
          f"{red:.1f} % fewer (median over patients)", red >= 90)
    m = oref["meta"]
    out += ["", (f"{len(pats)} patients x {m['days']:g} days, seed {m['seed']}. oref "
                 f"command: `{m['command']}` ({m['wall_s']:.0f} s); ours: "
                 f"`{ours['meta']['command']}`.")]
    return out


def main() -> int:
    des = _load(ROOT / "designs" / "summary.json")
    ann = _load(ROOT / "results" / "clinical" / "announced" / "study.json")
    una = _load(ROOT / "results" / "clinical" / "unannounced" / "study.json")
    L = ["# Clinical study: results (generated)", "",
         ("Written by `.venv/bin/python tools/clinical_report.py` (run by `make study`) from the "
         "committed files `designs/summary.json`, `results/clinical/announced/study.json` and "
         "`results/clinical/unannounced/study.json`. Method: [clinical.md](clinical.md)."), ""]
    if des is not None:
        rows = des["rows"]
        nv = [r["nrmse_validation_day"] for r in rows]
        L += ["## Per-patient designs", "",
              (f"{len(rows)} patients; command `{des['meta']['command']}`. Full table: "
              "[designs/summary.md](../designs/summary.md)."), "",
              "| quantity | median | min | max |", "|---|---|---|---|"]
        for key, name in (("nrmse_insulin_day", "NRMSE insulin day (fit)"),
                          ("nrmse_validation_day", "NRMSE validation day"),
                          ("coverage", "coverage of W"), ("w_lo", "w_lo mg/dL"),
                          ("w_hi", "w_hi mg/dL"), ("alpha", "α (steps)"),
                          ("facets", "C∞ facets"), ("vertices", "C∞ vertices"),
                          ("design_ms", "design time ms (C∞ + α)")):
            v = [r[key] for r in rows]
            L.append(f"| {name} | {np.median(v):.3g} | {min(v):.3g} | {max(v):.3g} |")
        st = {}
        for r in rows:
            st[r.get("status", "ok")] = st.get(r.get("status", "ok"), 0) + 1
        L += ["", "Design status: " + ", ".join(f"{k}: {v}" for k, v in sorted(st.items()))
              + f"; median NRMSE on the validation day {np.median(nv):.3f}.", ""]
    bench = _load(ROOT / "results" / "clinical" / "bench_study.json")
    if bench is not None:
        r = bench["runs"][-1]
        L += ["## Benchmark (`bench/bench_study.py --clinical --json > results/clinical/bench_study.json`)",
              "", f"{r['patient_days']:g} patient-days ({r['workers']} workers): "
              f"{r['patient_days_per_min']:.1f} patient-days per wall minute at load average "
              f"{bench['load_average'][0]:.1f}; worker CPU {r['cpu_s_per_patient_day']:.3f} s "
              f"per patient-day, i.e. {r['projected_patient_days_per_min_2_cores']:.1f} "
              "patient-days/min on 2 dedicated cores; time shares "
              + ", ".join(f"{k} {v:.1f} %" for k, v in r["share_pct"].items()) + ".", "",
              "| policy | decisions | wall median ms | wall p99 ms | CPU median ms | CPU p99 ms |",
              "|---|---|---|---|---|---|"]
        for pol, d in r["decision_ms"].get("by_policy", {}).items():
            L.append(f"| {pol} | {d['n']} | {d['wall_median_ms']:.3f} | {d['wall_p99_ms']:.3f} | "
                     f"{d['cpu_median_ms']:.3f} | {d['cpu_p99_ms']:.3f} |")
        L.append("")
    for name, st, unannounced in (("Announced meals (±20 % carb error)", ann, False),
                                  ("Unannounced meals", una, True)):
        if st is None:
            L += [f"## {name}", "", "(no result file)", ""]
            continue
        L += ([f"## {name}", ""] + _table(st) + ["", "Targets:", ""]
              + _targets(st, unannounced) + [""])
    par = _load(ROOT / "results" / "clinical" / "pareto" / "study.json")
    if par is not None and "pareto" in par:
        L += ["## Sleeping CGM: fixed-K, self-triggered and the guard (issue 21)", ""]
        L += _pareto(par, des) + [""]

    L += oref_sections(ann, una)
    (ROOT / "docs" / "clinical_results.md").write_text("\n".join(L))
    print(f"wrote {ROOT / 'docs' / 'clinical_results.md'}")
    return 0


def oref_sections(ann: dict | None, una: dict | None) -> list[str]:
    """OpenAPS oref0/oref1 (issue 22): per-patient consensus targets of every policy, and
    self-triggered against oref1, announced and unannounced."""
    res = ROOT / "results" / "clinical"
    ann2 = _load(res / "announced_oref_days" / "study.json")
    oa = _load(res / "oref" / "announced" / "study.json")
    ou = _load(res / "oref" / "unannounced" / "study.json")
    o0 = _load(res / "oref" / "announced_oref0" / "study.json")
    L = ["## Per-patient consensus targets (issue 22)", "",
         ("Patients meeting each target of the international consensus on CGM "
          "metrics (Battelino et al. 2019), per policy (of the patients column); from the study files above "
          "and `results/clinical/{announced_oref_days,oref/announced,oref/announced_oref0,"
          "oref/unannounced}/study.json`."),
         ""]
    studies = [(f"announced {st['meta']['days']:g} d", st) for st in (ann, ann2, oa, o0) if st]
    studies += [(f"unannounced {st['meta']['days']:g} d", st) for st in (una, ou) if st]
    L += consensus_table(studies) + [""]
    if ann is not None:
        L += ["Targets for our policies (announced, 30 x 7 days):", "",
              "| target | policy | measured | met |", "|---|---|---|---|"]
        for pol in ("self-triggered", "periodic"):
            rows = list(_rows(ann, pol).values())
            if not rows:
                continue
            for name, val, ok in (
                    ("every patient < 70 < 4 %",
                     f"max {max(r['below_70_pct'] for r in rows):.2f} %",
                     all(r["below_70_pct"] < 4 for r in rows)),
                    ("every patient < 54 < 1 %",
                     f"max {max(r['below_54_pct'] for r in rows):.2f} %",
                     all(r["below_54_pct"] < 1 for r in rows)),
                    (">= 28 of 30 patients TIR > 70 %",
                     f"{sum(r['tir_70_180_pct'] > 70 for r in rows)} of {len(rows)}",
                     sum(r["tir_70_180_pct"] > 70 for r in rows) >= 28),
                    ("no patient TIR < 50 %",
                     f"min {min(r['tir_70_180_pct'] for r in rows):.1f} %",
                     min(r["tir_70_180_pct"] for r in rows) >= 50)):
                L.append(f"| {name} | {pol} | {val} | {'met' if ok else 'NOT met'} |")
        L.append("")
    for name, ours, oref, unann in (("announced", ann2, oa, False),
                                    ("unannounced", una, ou, True)):
        L += [f"## Self-triggered against OpenAPS oref1, meals {name} (issue 22)", ""]
        if ours is None or oref is None:
            L += ["(no result file)", ""]
            continue
        L += oref_comparison(ours, oref, unann) + [""]
        if not unann and o0 is not None and _same_days(o0, oref):
            oref = {"meta": {"policies": ["oref0", "oref1"]},
                    "medians": {**o0["medians"], **oref["medians"]}}
            L += [f"oref0 / oref1 medians ({name}):", "", ("| policy | TIR % | < 70 % | < 54 % "
                  "| > 250 % | insulin U/day |"), "|---|---|---|---|---|---|"]
            for pol in oref["meta"]["policies"]:
                md = oref["medians"][pol]
                L.append(f"| {pol} | {md['tir_70_180_pct']:.1f} | {md['below_70_pct']:.2f} | "
                         f"{md['below_54_pct']:.2f} | {md['above_250_pct']:.1f} | "
                         f"{md['insulin_u_per_day']:.1f} |")
            L.append("")
    return L


if __name__ == "__main__":
    sys.exit(main())
