"""``aps-study report DIR``: tables, figures and a self-contained HTML page from a dataset.

From the successful rows of ``DIR/results`` (:mod:`aps_study.store`):

* medians over the replicates (patients x seeds) of every metric, per policy and per value of
  each axis that varies in the study (scenario, days, fault, loss, options, controller);
* paired differences against the baseline policy: rows matched on every other task column
  (same patient, seed, fault, ...), the median over pairs of (policy - baseline), and how many
  pairs got worse / better for the metrics with a direction;
* per patient group (adolescent, adult, child) for the patient models;
* figures (``fig_<metric>.png``: the median against the one numeric axis if there is one,
  else a box per policy) and ``report.html`` with the tables and the figures embedded.

Writes ``report.md``, ``report.json``, ``report.html`` and the figures into DIR; with
``--into DOC.md`` the tables also replace DOC.md's ``<!-- study:NAME:begin/end -->`` block.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from .paired import WORSE, cell, difference
from .store import Dataset, DatasetError, is_run_column

#: Columns that identify a task but are not study axes (replicates or bookkeeping).
ID_COLUMNS = ("key", "study", "model", "graph", "policy", "patient", "seed", "steps",
              "code_version")
#: Metrics drawn as figures, the first three present.
FIGURE_METRICS = ("tir_70_180_pct", "guaranteed_percent", "transmissions",
                  "outside_cinf_steps", "below_70_pct", "fallback_steps")


class ReportError(ValueError):
    """No dataset (one line)."""


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.2f}" if abs(v) < 10 else f"{v:.1f}"
    return str(v)


def _table(header: list[str], rows: list[list]) -> list[str]:
    return (["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows])


def analyse(rows: list[dict], baseline: str, order: list[str] | None = None) -> dict:
    """Axes, metrics, medians, paired differences and per-group medians of the ok rows
    (policies in ``order``, the study file's, where given)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    cols = list(dict.fromkeys(c for r in rows for c in r))
    metrics = [c for c in cols if c not in ID_COLUMNS and not is_run_column(c)
               and c not in ("days", "scenario", "fault", "loss")
               and not c.startswith(("opt_", "ctl_"))
               and all(isinstance(r.get(c), (int, float)) and not isinstance(r.get(c), bool)
                       for r in ok if r.get(c) is not None)
               and any(r.get(c) is not None for r in ok)]
    axes = [c for c in cols if (c in ("days", "scenario", "fault", "loss")
                                or c.startswith(("opt_", "ctl_")))
            and len({json.dumps(r.get(c)) for r in ok}) > 1]
    seen = {r["policy"] for r in ok}
    policies = [p for p in (order or []) if p in seen] + sorted(seen - set(order or []))

    def gkey(r: dict) -> tuple:
        return tuple(r.get(a) for a in axes)

    groups = sorted({gkey(r) for r in ok}, key=lambda g: json.dumps(g))
    med = []
    for g in groups:
        for p in policies:
            sel = [r for r in ok if gkey(r) == g and r["policy"] == p]
            if sel:
                med.append({"group": dict(zip(axes, g)), "policy": p, "n": len(sel),
                            **{m: float(np.median([r[m] for r in sel if r.get(m) is not None]))
                               for m in metrics if any(r.get(m) is not None for r in sel)}})
    match = [c for c in cols if c not in ("key", "policy") and not is_run_column(c)
             and c not in metrics]
    base = {tuple(json.dumps(r.get(c)) for c in match): r for r in ok
            if r["policy"] == baseline}
    pairs: dict[tuple, list[tuple[dict, dict]]] = {}
    for r in ok:
        if r["policy"] == baseline:
            continue
        b = base.get(tuple(json.dumps(r.get(c)) for c in match))
        if b is not None:
            pairs.setdefault((gkey(r), r["policy"]), []).append((r, b))
    paired = []
    for (g, p), prs in sorted(pairs.items(), key=lambda kv: (json.dumps(kv[0][0]),
                                                             policies.index(kv[0][1]))):
        d = {"group": dict(zip(axes, g)), "policy": p, "n": len(prs)}
        for m in metrics:
            diff = [r[m] - b[m] for r, b in prs
                    if r.get(m) is not None and b.get(m) is not None]
            if diff:
                d[m] = difference(diff, m)
        paired.append(d)
    per_group = []
    if any(r.get("patient") for r in ok):
        for grp in ("adolescent", "adult", "child"):
            for p in policies:
                sel = [r for r in ok if r["policy"] == p and
                       str(r.get("patient", "")).startswith(grp + "#")]
                if sel:
                    per_group.append({"patient_group": grp, "policy": p, "n": len(sel),
                                      **{m: float(np.median([r[m] for r in sel]))
                                         for m in metrics}})
    failed = [{"key": r["key"], "policy": r["policy"], "patient": r.get("patient"),
               "seed": r.get("seed"), "error": r.get("error")}
              for r in rows if r.get("status") != "ok"]
    return {"axes": axes, "metrics": metrics, "policies": policies, "baseline": baseline,
            "n_ok": len(ok), "n_failed": len(failed), "medians": med, "paired": paired,
            "per_group": per_group, "failed": failed}


def markdown(a: dict, name: str, command: str) -> str:
    """The report as Markdown."""
    mets, axes = a["metrics"], a["axes"]
    L = [f"# Study `{name}`: {a['n_ok']} tasks ok, {a['n_failed']} failed", "",
         ("Medians over the replicates (patients x seeds) of each group; regenerate with "
         f"`aps-study report DIR` after `{command}`."), "", "## Medians", ""]
    L += _table(axes + ["policy", "n"] + mets,
                [[m["group"][x] for x in axes] + [m["policy"], m["n"]] + [m.get(c) for c in mets]
                 for m in a["medians"]])
    if a["paired"]:
        keys = [m for m in mets if m in WORSE or m == "transmissions"] or mets
        L += ["", f"## Paired with {a['baseline']}", "",
              (f"Median over matched pairs of (policy - {a['baseline']}); (worse, better): "
              "pairs whose outcome got worse / better."), ""]
        L += _table(axes + ["policy", "pairs"] + keys, [
            [d["group"][x] for x in axes] + [d["policy"], d["n"]] + [
                cell(d[k], 2, " ({worse}, {better})") if k in d else ""
                for k in keys] for d in a["paired"]])
    if a["per_group"]:
        L += ["", "## Per patient group", ""]
        L += _table(["group", "policy", "n"] + mets,
                    [[g["patient_group"], g["policy"], g["n"]] + [g[m] for m in mets]
                     for g in a["per_group"]])
    if a["failed"]:
        L += ["", "## Failed tasks", ""]
        L += _table(["key", "policy", "patient", "seed", "error"],
                    [[f["key"], f["policy"], f["patient"], f["seed"], f["error"]]
                     for f in a["failed"]])
    return "\n".join(L) + "\n"


def write_figures(out: Path, rows: list[dict], a: dict) -> list[Path]:
    """fig_<metric>.png for the first three of :data:`FIGURE_METRICS` present."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r.get("status") == "ok"]
    numeric = [x for x in a["axes"] if all(isinstance(r.get(x), (int, float)) for r in ok)]
    made = []
    for m in [m for m in FIGURE_METRICS if m in a["metrics"]][:3]:
        fig, ax = plt.subplots(figsize=(7, 3.8))
        if len(numeric) == 1:
            x = numeric[0]
            for p in a["policies"]:
                xs = sorted({r[x] for r in ok if r["policy"] == p})
                ys = [np.median([r[m] for r in ok if r["policy"] == p and r[x] == v])
                      for v in xs]
                ax.plot(xs, ys, marker="o", label=p)
            ax.set_xlabel(x)
            ax.legend(fontsize=8)
        else:
            data = [[r[m] for r in ok if r["policy"] == p and r.get(m) is not None]
                    for p in a["policies"]]
            ax.boxplot(data)
            ax.set_xticks(range(1, len(a["policies"]) + 1), a["policies"])
        ax.set_ylabel(m + (" (median)" if len(numeric) == 1 else ""))
        fig.tight_layout()
        f = out / f"fig_{m}.png"
        fig.savefig(f, dpi=100)
        plt.close(fig)
        made.append(f)
    return made


def to_html(md: str, figs: list[Path], name: str) -> str:
    """A self-contained page: the Markdown tables as HTML tables, figures inline (base64)."""
    body, in_table = [], False
    for line in md.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if set("".join(cells)) <= set("-"):
                continue
            tag = "th" if not in_table else "td"
            if not in_table:
                body.append("<table>")
                in_table = True
            body.append("<tr>" + "".join(f"<{tag}>{html.escape(c)}</{tag}>" for c in cells)
                        + "</tr>")
            continue
        if in_table:
            body.append("</table>")
            in_table = False
        if line.startswith("## "):
            body.append(f"<h2>{html.escape(line[3:])}</h2>")
        elif line.startswith("# "):
            body.append(f"<h1>{html.escape(line[2:])}</h1>")
        elif line.strip():
            body.append(f"<p>{html.escape(line)}</p>")
    if in_table:
        body.append("</table>")
    for f in figs:
        b64 = base64.b64encode(f.read_bytes()).decode()
        body.append(f'<figure><img alt="{f.stem}" src="data:image/png;base64,{b64}">'
                    f"<figcaption>{f.stem}</figcaption></figure>")
    style = ("body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;"
             "font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(name)}"
            f"</title><style>{style}</style></head><body>\n" + "\n".join(body)
            + "\n</body></html>\n")


def embed(md: str, name: str, target: Path) -> None:
    """Replace the block between ``<!-- study:NAME:begin -->`` and ``<!-- study:NAME:end -->``
    in ``target`` with the report's tables (headings as bold lines), so a document's tables
    come from the dataset."""
    begin, end = f"<!-- study:{name}:begin -->", f"<!-- study:{name}:end -->"
    try:
        doc = target.read_text()
    except OSError as exc:
        raise ReportError(f"--into: cannot read {target} ({exc.strerror})") from None
    if begin not in doc or end not in doc or doc.index(begin) > doc.index(end):
        raise ReportError(f"--into: {target} has no '{begin}' ... '{end}' block")
    lines = md.splitlines()[1:]  # without the title
    body = "\n".join(f"**{x[3:]}**" if x.startswith("## ") else x for x in lines).strip()
    head, rest = doc.split(begin, 1)
    target.write_text(head + begin + "\n" + body + "\n" + end + rest.split(end, 1)[1])


def _study_meta(f: Path) -> dict:
    """``study.json`` written by ``aps-study run`` ({} if absent); a damaged one is a
    ReportError naming the file."""
    if not f.is_file():
        return {}
    try:
        meta = json.loads(f.read_bytes()[:16 * 2**20])
    except (ValueError, OSError) as exc:
        raise ReportError(f"{f}: not a study.json written by aps-study run "
                          f"({type(exc).__name__})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("keys", []), list) or not all(
            isinstance(meta.get(k, ""), str) for k in ("name", "command", "baseline")) or not (
            isinstance(meta.get("policies", []), list)
            and all(isinstance(p, str) for p in meta.get("policies", []))):
        raise ReportError(f"{f}: not a study.json written by aps-study run")
    return meta


def write_report(out: Path, baseline: str | None = None, figures: bool = True,
                 into: Path | None = None) -> list[Path]:
    """report.md, report.json, report.html (+ figures) in ``out``, and the tables into the
    marked block of ``into`` if given; returns the files written."""
    data = Dataset(out)
    if not data.results.is_dir() or not any(data.results.glob("*.parquet")):
        raise ReportError(f"{out}: no results dataset (run 'aps-study run STUDY --out {out}')")
    meta = _study_meta(out / "study.json")
    try:
        rows = data.rows()
    except DatasetError as exc:
        raise ReportError(str(exc)) from None
    for r in rows:
        if not isinstance(r.get("policy"), str):
            raise ReportError(f"{data.results / (str(r['key']) + '.parquet')}: not a row of "
                              "aps-study (no policy); move it away or delete it")
    if "keys" in meta:  # only the current study's tasks (see cli.cmd_run)
        keep = {k for k in meta["keys"] if isinstance(k, str)}
        rows = [r for r in rows if r["key"] in keep]
        if not rows:
            raise ReportError(f"{out}: none of the study's tasks has a row yet")
    pols = {r["policy"] for r in rows}
    base = baseline or meta.get("baseline") or rows[0]["policy"]
    if base not in pols:
        raise ReportError(f"--baseline: {base!r} is not a policy of the dataset "
                          f"({', '.join(sorted(pols))})")
    a = analyse(rows, base, meta.get("policies"))
    name = meta.get("name", out.name)
    md = markdown(a, name, meta.get("command", "aps-study run"))
    figs = write_figures(out, rows, a) if figures and a["n_ok"] else []
    files = [out / "report.md", out / "report.json", out / "report.html"]
    files[0].write_text(md)
    files[1].write_text(json.dumps(a, indent=1))
    files[2].write_text(to_html(md, figs, name))
    if into is not None:
        embed(md, name, into)
        files.append(into)
    return files + figs

