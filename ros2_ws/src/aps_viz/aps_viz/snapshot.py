"""``aps-viz-snapshot BAG --out PNG``: the Foxglove layout's panels drawn with matplotlib.

Where no browser can load Foxglove, this renders what the layout
(``viz/aps.foxglove-layout.json``) shows, from a bag of a run: every Plot panel's message
paths (evaluated on the bag's messages, x = log time in hours), the 3-D scene built by the
same :class:`aps_viz.scene.Scene` the bridge serves, the safety-event table and the worst
``/diagnostics`` level per component. Message paths: ``/topic.field``, ``.field[i]``,
``.field[:].sub`` (Foxglove's syntax, the subset the layout uses).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .scene import SCENE_TOPIC, Scene

_TOKEN = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(-?\d+|:)\]")


def split_path(path: str) -> tuple[str, str]:
    """``/topic.a.b[0]`` -> (``/topic``, ``.a.b[0]``)."""
    m = re.match(r"(/[A-Za-z0-9_/]*?)((?:\.|\[).*)$", path)
    if m is None:
        raise ValueError(f"not a message path: {path!r}")
    return m.group(1), m.group(2)


def evaluate(msg: Any, fields: str) -> list[Any]:
    """The values a message path's field part selects in ``msg`` (a list: ``[:]`` fans
    out). Raises AttributeError/IndexError when the path does not fit the message."""
    vals = [msg]
    pos = 0
    for m in _TOKEN.finditer(fields):
        if m.start() != pos:
            raise ValueError(f"cannot parse {fields!r} at {fields[pos:]!r}")
        pos = m.end()
        name, index = m.groups()
        if name is not None:
            vals = [getattr(v, name) for v in vals]
        elif index == ":":
            vals = [x for v in vals for x in v]
        else:
            vals = [v[int(index)] for v in vals]
    if pos != len(fields):
        raise ValueError(f"cannot parse {fields!r} at {fields[pos:]!r}")
    return vals


def plot_panels(layout: dict) -> dict[str, tuple[str, list[tuple[str, str]]]]:
    """Plot panels of a layout: id -> (title, [(label, message path)])."""
    out = {}
    for pid, cfg in layout["configById"].items():
        if pid.startswith("Plot!"):
            out[pid] = (cfg.get("title", pid), [(p.get("label", p["value"]), p["value"])
                                                for p in cfg["paths"] if p.get("enabled", True)])
    return out


def layout_topics(layout: dict) -> set[str]:
    """Every topic a layout's panels read."""
    topics = {split_path(p)[0] for _, paths in plot_panels(layout).values() for _, p in paths}
    for pid, cfg in layout["configById"].items():
        if pid.startswith("3D!"):
            topics |= set(cfg.get("topics", {}))
        for key in ("topicPath", "topicToRender"):
            if key in cfg:
                topics.add(cfg[key])
    return topics


def snapshot(bag: str, layout_file: str, out: str, system_file: str) -> Path:
    """Render the layout's panels for ``bag`` into the PNG ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from aps_bag.bagfile import BagReader
    from aps_common.diagnostics import LEVEL_NAMES, worst
    from aps_offline.design import load_design
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    layout = json.loads(Path(layout_file).read_text())
    panels = plot_panels(layout)
    reader = BagReader(bag)
    wanted = {split_path(p)[0] for _, paths in panels.values() for _, p in paths}
    wanted |= {"/plant/state", "/cgm/measurement", "/controller/estimate", "/safety/events",
               "/diagnostics"}
    series: dict[str, tuple[list[float], list[float]]] = {}
    scene = Scene(load_design(system_file).C)
    events, levels = [], {}
    for m, d in reader.decoded(sorted(wanted & set(reader.topics))):
        hours = m.log_time / 3.6e12
        for _, paths in panels.values():
            for _, p in paths:
                topic, fields = split_path(p)
                if topic == m.topic:
                    xs, ys = series.setdefault(p, ([], []))
                    for v in evaluate(d, fields):
                        xs.append(hours)
                        ys.append(float(v))
        if m.topic == "/plant/state":
            scene.on_state(int(d.step), list(d.state))
        elif m.topic == "/cgm/measurement":
            scene.on_transmission(int(d.step))
        elif m.topic == "/safety/events":
            events.append((int(d.step), d.source_node, int(d.kind), d.reason))
        elif m.topic == "/diagnostics":
            for s in d.status:
                lv = s.level[0] if isinstance(s.level, bytes) else int(s.level)
                levels[s.name] = worst([levels.get(s.name, 0), lv])
    fig = plt.figure(figsize=(15, 9))
    grid = fig.add_gridspec(2, 2, width_ratios=[1.1, 1])
    for i, (title, paths) in enumerate(list(panels.values())[:2]):
        ax = fig.add_subplot(grid[i, 0])
        for label, p in paths:
            xs, ys = series.get(p, ([], []))
            style = "." if "[:]" in p else "-"
            ax.plot(xs, ys, style, label=label, ms=3, lw=1)
        ax.set_title(f"{title}  [Plot panel]")
        ax.set_xlabel("simulated time (h)")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    ax = fig.add_subplot(grid[0, 1], projection="3d")
    tri = scene.mesh.reshape(-1, 3, 3)
    ax.add_collection3d(Poly3DCollection(tri, facecolor=(0.2, 0.45, 0.9, 0.07),
                                         edgecolor=(0.2, 0.3, 0.6, 0.3), linewidths=0.3))
    if scene.path:
        P = np.array(scene.path)
        ax.plot(P[:, 0], P[:, 1], P[:, 2], color="0.4", lw=0.8, label="state path")
    if scene.transmissions:
        T = np.array(scene.transmissions)
        ax.scatter(T[:, 0], T[:, 1], T[:, 2], color="orange", s=10, label="transmissions")
    if scene.state is not None:
        ax.scatter(*scene.state, color="red", s=40, label="state now")
    V = scene.vertices
    for setter, k in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
        setter(V[:, k].min(), V[:, k].max())
    ax.set_xlabel("$x_1$")
    ax.set_ylabel("$x_2$")
    ax.set_zlabel("$x_3$")
    ax.set_title(f"C∞ and the state  [3D panel, {SCENE_TOPIC}]")
    ax.legend(loc="upper left", fontsize=8)
    ax = fig.add_subplot(grid[1, 1])
    ax.axis("off")
    rows = [f"step {s:4d}  {n:10s} kind {k}  {r[:60]}" for s, n, k, r in events[:14]]
    if len(events) > 14:
        rows.append(f"... {len(events) - 14} more")
    diag = [f"{name:24s} worst {LEVEL_NAMES.get(lv, lv)}" for name, lv in sorted(levels.items())]
    ax.text(0, 1, "Safety events  [Table panel, /safety/events]\n\n" +
            ("\n".join(rows) if rows else "(none)") +
            "\n\nDiagnostics  [DiagnosticSummary panel, /diagnostics]\n\n" + "\n".join(diag),
            va="top", family="monospace", fontsize=8, transform=ax.transAxes)
    where = Path(bag).resolve()
    fig.suptitle(f"Foxglove layout {Path(layout_file).name}, rendered with matplotlib from "
                 f"{where.parent.name}/{where.name}")
    fig.tight_layout()
    out_p = Path(out)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    try:  # written and flushed here, so a full disk or a bad path is an error, not a success
        out_p.parent.mkdir(parents=True, exist_ok=True)
        with open(out_p, "wb") as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        raise ValueError(f"--out: cannot write {out_p} ({exc.strerror or exc})") from None
    return out_p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aps-viz-snapshot``."""
    p = argparse.ArgumentParser(prog="aps-viz-snapshot", description=__doc__.splitlines()[0])
    p.add_argument("bag")
    p.add_argument("--layout", default="viz/aps.foxglove-layout.json")
    p.add_argument("--config", default="offline/configs/paper.yaml", help="system YAML file")
    p.add_argument("--out", required=True, help="PNG file")
    args = p.parse_args(argv)
    from aps_bag.bagfile import BagError
    from aps_offline.system import ConfigError

    try:
        for f, what in ((args.layout, "--layout"), (args.config, "--config")):
            if not Path(f).is_file():
                raise ValueError(f"{what}: no such file {f}")
        print(f"snapshot: {snapshot(args.bag, args.layout, args.out, args.config)}")
    except (BagError, ConfigError, ValueError, json.JSONDecodeError) as exc:
        print(f"aps-viz-snapshot: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
