"""``aps-bag report``: figures of a run from its bag, and one self-contained HTML page.

Figures (PNG): ``glucose.png`` (glucose over time, 110 + deviation, with the CGM transmission
instants marked), ``insulin.png`` (the insulin the pump delivered, fallback steps marked),
``invariant_3d.png`` and ``invariant_2d.png`` (the true state trajectory inside C∞, in 3-D and
in the three 2-D coordinate projections) and ``gaps.png`` (histogram of the gaps between
transmissions against α). C∞ is computed from the system YAML the run recorded in its RunInfo
(``aps_offline.design.compute_design``). ``report.html`` embeds the images (base64) next to the
run's summary table.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from aps_common.events import event_weight

from .analysis import SOURCE_FALLBACK, RunData, count, load_run, samples_of
from .bagfile import BagError, BagReader


def _design(info: Any):
    from aps_offline.design import compute_design
    from aps_offline.system import parse_yaml, system_from_dict

    return compute_design(system_from_dict(parse_yaml(info.config_yaml, "RunInfo.config_yaml"),
                                           "RunInfo"))


def _hours(steps: list[int] | np.ndarray, ts_min: float) -> np.ndarray:
    return np.asarray(steps, dtype=float) * ts_min / 60.0


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def fig_glucose(data: RunData, ts: float, out: Path, band: tuple[float, float] | None) -> Path:
    steps = sorted(data.states)
    g = [data.states[t].glucose_mg_dl for t in steps]
    fig, ax = plt.subplots(figsize=(9, 3.6))
    if band is not None:
        ax.axhspan(*band, color="tab:blue", alpha=0.08, label="glucose range of C∞")
    ax.plot(_hours(steps, ts), g, color="tab:blue", lw=1.3, label="glucose (plant)")
    tx = [m.step for m in data.measurements]
    ax.plot(_hours(tx, ts), [samples_of(m)[-1][1] for m in data.measurements], "o", ms=3.2,
            color="tab:red", label=f"CGM transmission ({len(tx)})")
    ax.plot(_hours(tx, ts), np.full(len(tx), ax.get_ylim()[0]), "|", color="tab:red", ms=8)
    ax.axhline(110, color="0.5", lw=0.8, ls="--")
    ax.set_xlabel("time (h)")
    ax.set_ylabel("glucose (mg/dL)")
    ax.set_title("Blood glucose and CGM transmission instants")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, out / "glucose.png")


def fig_insulin(data: RunData, ts: float, out: Path) -> Path:
    steps = sorted(data.deliveries)
    fig, ax = plt.subplots(figsize=(9, 3.2))
    if steps:
        u = np.array([list(data.deliveries[t].input) for t in steps], dtype=float)
        for j in range(u.shape[1]):
            ax.step(_hours(steps, ts), u[:, j], where="post", lw=1.2,
                    label=f"u{j + 1} delivered" if u.shape[1] > 1 else "delivered")
        fb = [t for t in steps if data.deliveries[t].source == SOURCE_FALLBACK]
        if fb:
            ax.plot(_hours(fb, ts), u[[steps.index(t) for t in fb], 0], "x", color="tab:red",
                    label=f"fallback ({len(fb)})")
    ax.axhline(0, color="0.5", lw=0.8, ls="--")
    ax.set_xlabel("time (h)")
    ax.set_ylabel("insulin (dev. from basal,\nmodel units / step)")
    ax.set_title("Insulin delivered by the pump")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, out / "insulin.png")


def _polygon(P: Any) -> np.ndarray:
    """Vertices of a 2-D polytope in order around it."""
    V = P.vertices()
    c = V.mean(axis=0)
    return V[np.argsort(np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0]))]


def fig_invariant(data: RunData, design: Any, out: Path) -> list[Path]:
    from aps_offline.figures import draw_polytope

    steps = [t for t in sorted(data.states) if len(data.states[t].state)]
    if not steps:  # patients: no state in model coordinates
        return []
    X = np.array([list(data.states[t].state) for t in steps], dtype=float)
    tx = {m.step for m in data.measurements}
    Xt = np.array([list(data.states[t].state) for t in steps if t in tx], dtype=float)
    C = design.C
    n = C.dim
    paths = []
    if n >= 3:
        C3 = C if n == 3 else C.project([0, 1, 2])
        fig = plt.figure(figsize=(6.4, 5.4))
        ax = fig.add_subplot(projection="3d")
        draw_polytope(ax, C3, "tab:blue", 0.12, "C∞ vertices")
        ax.plot(X[:, 0], X[:, 1], X[:, 2], color="k", lw=1.0, label="state trajectory")
        if len(Xt):
            ax.scatter(Xt[:, 0], Xt[:, 1], Xt[:, 2], color="tab:red", s=8,
                       label="at transmissions")
        V = np.vstack([C3.vertices(), X[:, :3]])
        lo, hi = V.min(axis=0), V.max(axis=0)
        pad = 0.05 * np.maximum(hi - lo, 1e-9)
        for k, (setlim, setlabel) in enumerate(((ax.set_xlim, ax.set_xlabel),
                                                (ax.set_ylim, ax.set_ylabel),
                                                (ax.set_zlim, ax.set_zlabel))):
            setlim(lo[k] - pad[k], hi[k] + pad[k])
            setlabel(f"$x_{k + 1}$ (mg/dL)")
        ax.set_title("State trajectory inside C∞" + ("" if n == 3 else " (x1..x3)"))
        ax.legend(loc="upper left", fontsize=8)
        paths.append(_save(fig, out / "invariant_3d.png"))
    pairs = [(i, j) for i in range(min(n, 3)) for j in range(i + 1, min(n, 3))]
    if pairs:
        fig, axes = plt.subplots(1, len(pairs), figsize=(4.4 * len(pairs), 4.0), squeeze=False)
        for ax, (i, j) in zip(axes[0], pairs):
            poly = _polygon(C.project([i, j]))
            ax.fill(poly[:, 0], poly[:, 1], color="tab:blue", alpha=0.15, label="C∞ projection")
            ax.plot(*np.vstack([poly, poly[:1]]).T, color="tab:blue", lw=0.8)
            ax.plot(X[:, i], X[:, j], color="k", lw=0.8, label="trajectory")
            if len(Xt):
                ax.plot(Xt[:, i], Xt[:, j], "o", ms=2.5, color="tab:red",
                        label="at transmissions")
            ax.set_xlabel(f"$x_{i + 1}$ (mg/dL)")
            ax.set_ylabel(f"$x_{j + 1}$ (mg/dL)")
            ax.set_title(f"($x_{i + 1}$, $x_{j + 1}$)")
        axes[0][0].legend(loc="best", fontsize=7)
        fig.suptitle("State trajectory in 2-D projections of C∞")
        paths.append(_save(fig, out / "invariant_2d.png"))
    return paths


def fig_gaps(c: dict[str, Any], out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    hist = {int(k): v for k, v in c["gap_histogram"].items()}
    if hist:
        ax.bar(list(hist), list(hist.values()), width=0.6, color="tab:blue")
        for k, v in hist.items():
            ax.text(k, v, str(v), ha="center", va="bottom", fontsize=8)
    if c["alpha"] is not None:
        ax.axvline(c["alpha"] + 0.5, color="tab:red", ls="--", lw=1,
                   label=f"α = {c['alpha']} (gaps must be ≤ α)")
        ax.legend(fontsize=8)
    hi = max([*hist, c["alpha"] or 1]) + 1
    ax.set_xticks(range(1, hi))
    ax.set_xlim(0.3, hi - 0.3)
    ax.set_xlabel("gap between transmissions (steps of 5 min)")
    ax.set_ylabel("count")
    ax.set_title(f"{c['transmissions']} transmissions over {c['steps']} steps")
    return _save(fig, out / "gaps.png")


def summary_table(bag: Path, data: RunData, c: dict[str, Any], design: Any) -> dict[str, Any]:
    """The run's summary as the report shows it."""
    info = data.info
    reader = BagReader(bag)
    t0, t1 = reader.time_range()
    glucose = [s.glucose_mg_dl for _, s in sorted(data.states.items())]
    rows: dict[str, Any] = {
        "system": c["system"], "policy": c["policy"],
        "seed": None if info is None else int(info.seed),
        "steps": c["steps"], "alpha": c["alpha"],
        "transmissions": c["transmissions"],
        "periodic_transmissions": c["periodic_transmissions"],
        "reduction_percent": c["reduction_percent"],
        "min_gap": c["min_gap"], "max_gap": c["max_gap"],
        "all_gaps_within_alpha": c["all_gaps_within_alpha"],
        "schedules": len(data.schedules), "deliveries": len(data.deliveries),
        "fallback_steps": sum(d.source == SOURCE_FALLBACK for d in data.deliveries.values()),
        "safety_events": sum(event_weight(e) for e in data.events),
        "glucose_min_mg_dl": round(min(glucose), 3) if glucose else None,
        "glucose_max_mg_dl": round(max(glucose), 3) if glucose else None,
    }
    if design is not None:
        rows["state_violations"] = sum(
            not design.C.contains_point(np.asarray(s.state, dtype=float), 1e-6)
            for s in data.states.values() if len(s.state))
        rows["C_inf_facets"] = design.C.n_constraints
    rows.update({"bag_messages": reader.message_count,
                 "bag_duration_s": round((t1 - t0) / 1e9, 3),
                 "bag_size_bytes": sum(f.stat().st_size for f in reader.files)})
    return rows


def _glucose_band(design: Any) -> tuple[float, float] | None:
    V = design.C.vertices()
    if not len(V):
        return None
    g = np.array([design.system.glucose(v) for v in V])
    return float(g.min()), float(g.max())


def render_html(title: str, table: dict[str, Any], images: list[Path]) -> str:
    """One self-contained page: the summary table and the figures inlined as base64."""
    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}" if math.isfinite(v) else str(v)
        return html.escape(str(v))

    rows = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{cell(v)}</td></tr>"
                     for k, v in table.items())
    figs = "\n".join(
        f'<figure><img alt="{p.stem}" src="data:image/png;base64,'
        f'{base64.b64encode(p.read_bytes()).decode()}"><figcaption>{p.stem}</figcaption>'
        "</figure>" for p in images)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; color: #222; }}
table {{ border-collapse: collapse; margin-bottom: 2em; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.7em; text-align: left; }}
th {{ background: #f3f3f3; font-weight: normal; }}
figure {{ margin: 0 0 2em 0; }} img {{ max-width: 100%; }}
figcaption {{ color: #666; font-size: 0.9em; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
<h2>Summary</h2>
<table>
{rows}
</table>
<h2>Figures</h2>
{figs}
</body></html>
"""


def report(bag: str | Path, out: str | Path) -> dict[str, Any]:
    """Write the figures and ``report.html`` for ``bag`` into ``out``; returns paths+table."""
    bag, out = Path(bag), Path(out)
    data = load_run(bag)
    if not data.states:
        raise BagError(f"{bag}: no /plant/state messages to plot")
    out.mkdir(parents=True, exist_ok=True)
    c = count(bag, data)
    design = _design(data.info) if data.info is not None and data.info.config_yaml else None
    ts = design.system.sample_time_min if design is not None else 5.0
    images = [fig_glucose(data, ts, out, _glucose_band(design) if design else None),
              fig_insulin(data, ts, out)]
    if design is not None:
        images += fig_invariant(data, design, out)
    images.append(fig_gaps(c, out))
    table = summary_table(bag, data, c, design)
    title = f"APS run: {c['policy'] or 'unknown policy'} on {c['system'] or 'unknown system'}"
    page = out / "report.html"
    page.write_text(render_html(title, table, images))
    return {"html": str(page), "figures": [str(p) for p in images], "summary": table}
