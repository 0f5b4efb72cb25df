"""``aps-offline``: the command-line front end of the offline computations.

Exit codes: 0 success, 2 bad input (one line on stderr naming the problem), 3 the invariant
set did not converge (or is empty), 1 a check failed (``verify``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from .invariant import InvariantResult, certify_invariance, max_rci
from .lp import SOLVER_NAME
from .polytope import DEFAULT_RTOL, Polytope
from .safe_time import SafeTimeResult, feasible_set, safe_time, safe_time_bounded
from .schedule import (
    ScheduleError,
    extend_schedule,
    gaps,
    reduction_percent,
    transmissions_periodic,
    validate_schedule,
)
from .system import ConfigError, System, load_system

EXIT_BAD_INPUT, EXIT_NOT_CONVERGED, EXIT_CHECK_FAILED = 2, 3, 1


def _progress(k: int, facets: int, elapsed: float) -> None:
    print(f"\r  Pre-set iteration {k}: {facets} facets, {elapsed:.2f} s", end="",
          file=sys.stderr, flush=True)


class UsageError(ValueError):
    """A command-line value is out of range; printed as one line, exit code 2."""


def compute_invariant(system: System, args: argparse.Namespace) -> InvariantResult:
    """C∞ with the budgets from the command line, progress on stderr.

    Runs in a worker process with a hard deadline (``isolate``), so ``--time-budget`` holds
    even inside one long Qhull call.
    """
    res = max_rci(system, max_iter=args.max_iter, time_budget_s=args.time_budget,
                  max_facets=args.facet_budget,
                  memory_budget_bytes=args.memory_budget * 2**20, isolate=True,
                  on_iteration=_progress if sys.stderr.isatty() or args.progress else None)
    if sys.stderr.isatty() or args.progress:
        print(file=sys.stderr)
    return res


def _print_invariant(system: System, res: InvariantResult) -> None:
    print(f"system {system.name}: n={system.n}, m={system.m}, p={system.p}")
    if res.converged:
        print(f"C∞ converged after {res.iterations} iterations: "
              f"{res.set.n_constraints} facets, {len(res.set.vertices())} vertices "
              f"({res.elapsed_s:.3f} s)")
    elif res.status == "empty":
        print(f"C∞ is empty after {res.iterations} iterations: {res.reason}")
    else:
        print(f"C∞ did not converge: {res.reason} (after {res.iterations} iterations, "
              f"{res.elapsed_s:.1f} s)")
        print("facet growth per iteration: " + " ".join(map(str, res.facets)))


def _print_table(st: SafeTimeResult) -> None:
    capped = (f" (capped: X_j = C∞ still holds at --j-max {st.alpha}, so alpha >= "
              f"{st.alpha}; alpha_capped: true)") if st.capped else ""
    print(f"safe time ({st.method} method): alpha = {st.alpha}{capped}")
    print("   j  vertices pass  X_j empty  X_j = C∞")
    for r in st.table:
        print(f"{r.j:4d}  {r.vertices_pass:5d} / {r.n_vertices:<5d}  {r.empty!s:>9}  "
              f"{r.equals_C!s:>8}")


def _set_json(P: Polytope) -> dict:
    return {"H": P.H.tolist(), "h": P.h.tolist()}


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Everything the paper computes, with results.json and the figures."""
    system = load_system(args.config)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out: cannot create {out} ({exc.strerror or exc})") from None
    timings: dict[str, float] = {}
    res = compute_invariant(system, args)
    timings["rci_s"] = res.elapsed_s
    _print_invariant(system, res)
    results: dict = {
        "system": system.name, "config": str(args.config), "lp_solver": SOLVER_NAME,
        "rtol": DEFAULT_RTOL, "status": res.status, "converged": res.converged,
        "iterations": res.iterations, "facet_growth": res.facets,
        "facets": None, "vertices": None, "alpha": None, "reduction_percent": None,
        "invariant_set": None, "safe_time_table": [], "certificate": None,
        "timings_s": timings,
    }
    if not res.converged:
        write_output(out / "results.json", json.dumps(results, indent=2), "--out")
        print(f"wrote {out / 'results.json'}")
        return EXIT_NOT_CONVERGED
    C = res.set
    t = time.perf_counter()
    st = _bounded_safe_time(system, C, "vertex", args)
    timings["alpha_vertex_s"] = time.perf_counter() - t
    if not st.complete:
        print(f"safe time: {st.reason}; alpha not determined beyond j = {st.last_j}")
        results.update(status="alpha_not_determined", reason=st.reason)
        write_output(out / "results.json", json.dumps(results, indent=2), "--out")
        print(f"wrote {out / 'results.json'}")
        return EXIT_NOT_CONVERGED
    cert = certify_invariance(system, C)
    _print_table(st)
    print(f"invariance certificate: {'passed' if cert.passed else 'FAILED'}, largest violation "
          f"{cert.max_violation:.3g} (tol {cert.tol:.1g}) over {cert.n_vertices} vertices")
    horizon = args.horizon
    n_tx = transmissions_periodic(horizon, st.alpha) if st.alpha >= 1 else horizon
    red = reduction_percent(n_tx, horizon)
    print(f"every-alpha schedule over {horizon} steps: {n_tx} transmissions instead of "
          f"{horizon}: {red:.2f} % fewer")
    results.update(
        facets=C.n_constraints, vertices=len(C.vertices()), alpha=st.alpha,
        alpha_capped=st.capped, j_max=args.j_max,
        reduction_percent=round(red, 4), horizon_steps=horizon, transmissions=n_tx,
        invariant_set=_set_json(C), safe_time_table=[r.as_dict() for r in st.table],
        certificate={"passed": cert.passed, "max_violation": cert.max_violation,
                     "tol": cert.tol},
    )
    # The default method's answer is on disk before the cross-check starts.
    write_output(out / "results.json", json.dumps(results, indent=2), "--out")
    t = time.perf_counter()
    st_proj = _cross_check(system, C, st, args)
    timings["alpha_projection_s"] = time.perf_counter() - t
    agree = _report_cross_check(st, st_proj, _cross_budget(args))
    results.update(
        safe_time_table_projection=[] if st_proj is None else [r.as_dict() for r in st_proj.table],
        methods_agree=agree, cross_check_complete=st_proj is not None and st_proj.complete,
        cross_checked_up_to_j=0 if st_proj is None else st_proj.last_j,
        cross_check_budget_s=args.cross_check_budget)
    if system.n == 3 and not args.no_figures:
        from .figures import fig_feasible_sets, fig_invariant

        t = time.perf_counter()
        fig_invariant(C, system.X, out)
        sets = {}
        for row in st.table:
            if row.j in (2, 3, 4) or (row.j >= 2 and row.j == len(st.table)):
                sets[row.j] = None if row.empty else feasible_set(system, C, row.j)
        fig_feasible_sets(C, system.X, sets, out)
        timings["figures_s"] = time.perf_counter() - t
    elif system.n != 3:
        print("figures skipped: they are drawn for 3-state systems")
    write_output(out / "results.json", json.dumps(results, indent=2), "--out")
    print(f"wrote {out / 'results.json'} and figures in {out}")
    return 0 if (cert.passed and agree) else EXIT_CHECK_FAILED


def _bounded_safe_time(system: System, C: Polytope, method: str,
                       args: argparse.Namespace, time_budget: float | None = None) -> SafeTimeResult:
    """safe_time under the command line's time and memory budgets (forked worker)."""
    return safe_time_bounded(system, C, method,  # type: ignore[arg-type]
                             args.j_max, args.time_budget if time_budget is None else time_budget,
                             args.memory_budget * 2**20, full_table=args.table)


def _cross_check(system: System, C: Polytope, st: SafeTimeResult,
                 args: argparse.Namespace) -> SafeTimeResult | None:
    """The projection cross-check (the paper's Algorithm 1, exponential in j) under its own
    small budget ``--cross-check-budget`` (0: skipped). Prints its verdict; None if skipped."""
    if args.cross_check_budget == 0:
        print("projection method: cross-check skipped (--cross-check-budget 0): "
              "not cross-checked beyond j = 0")
        return None
    st_proj = _bounded_safe_time(system, C, "projection", args,
                                 min(args.cross_check_budget, args.time_budget))
    return st_proj


def _report_cross_check(st: SafeTimeResult, st_proj: SafeTimeResult | None,
                        budget_s: float | None = None) -> bool:
    """Print the projection cross-check's verdict; True if it agrees where it got to."""
    if st_proj is None:
        return True
    agree = all(a.empty == b.empty and a.equals_C == b.equals_C
                for a, b in zip(st.table, st_proj.table))
    if st_proj.complete:
        agree = agree and st.alpha == st_proj.alpha and len(st.table) == len(st_proj.table)
        print(f"projection method: alpha = {st_proj.alpha} "
              f"({'agrees' if agree else 'DISAGREES'})")
    else:
        why = (f"cross-check stopped by its {budget_s:g} s budget (--cross-check-budget), "
               f"{st_proj.reason}" if budget_s is not None else st_proj.reason)
        print(f"projection method: {why}: not cross-checked beyond j = "
              f"{st_proj.last_j} ({'agrees' if agree else 'DISAGREES'} up to there)")
    return agree


def _cross_budget(args: argparse.Namespace) -> float:
    return min(args.cross_check_budget, args.time_budget)


def cmd_invariant(args: argparse.Namespace) -> int:
    """C∞ only."""
    system = load_system(args.config)
    res = compute_invariant(system, args)
    _print_invariant(system, res)
    if args.json and res.converged:
        write_output(args.json, json.dumps(_set_json(res.set), indent=2), "--json")
    return 0 if res.converged else EXIT_NOT_CONVERGED


def cmd_safe_time(args: argparse.Namespace) -> int:
    """α and the per-j table, with one or both methods."""
    system = load_system(args.config)
    res = compute_invariant(system, args)
    if not res.converged:
        _print_invariant(system, res)
        return EXIT_NOT_CONVERGED
    if args.sensor_error is not None:
        return _sensor_error_table(system, res.set, args)
    methods = ["vertex", "projection"] if args.method == "both" else [args.method]
    for m in methods:
        st = _bounded_safe_time(system, res.set, m, args)
        _print_table(st)
        if not st.complete:
            print(f"{m} method: {st.reason}: not determined beyond j = {st.last_j}")
            return EXIT_NOT_CONVERGED
    return 0


def _sensor_errors(text: str) -> list[float]:
    """``--sensor-error``: comma-separated bounds v_max >= 0 [mg/dL]."""
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of "
                                         "numbers") from None
    if not vals or not all(math.isfinite(v) and v >= 0 for v in vals):
        raise argparse.ArgumentTypeError(f"sensor error bounds must be finite and >= 0: "
                                         f"{text!r}")
    return vals


def _sensor_error_table(system, C, args: argparse.Namespace) -> int:
    """α(v_max) for each bound (:mod:`aps_offline.output_feedback`)."""
    from .output_feedback import safe_time_with_error

    results = [safe_time_with_error(system, C, v, j_max=args.j_max) for v in args.sensor_error]
    print(f"{'v_max mg/dL':>11}  {'estimator':>9}  {'alpha':>5}  {'rho(F)':>7}  "
          f"{'est. set facets':>15}  error box |e_i| <= r_i [mg/dL]")
    for r in results:
        box = ", ".join("inf" if not math.isfinite(x) else f"{x:.3g}" for x in r.error_box)
        print(f"{r.v_max:>11g}  {r.estimator:>9}  {r.alpha:>5d}  {r.spectral_radius:>7.3f}  "
              f"{r.estimate_set_facets:>15d}  [{box}]")
    if args.json:
        doc = {"config": str(args.config), "C_inf_facets": C.minimal().n_constraints,
               "solver": "HiGHS (highspy)", "rows": [r.as_dict() for r in results]}
        write_output(args.json, json.dumps(doc, indent=2, default=float), "--json")
        print(f"written: {args.json}")
    return 0


def cmd_schedule(args: argparse.Namespace) -> int:
    """Validate a transmission schedule and count its energy over a horizon."""
    alpha = args.alpha
    if alpha is None:
        if not args.config:
            raise ScheduleError("give --alpha or --config")
        system = load_system(args.config)
        res = compute_invariant(system, args)
        if not res.converged:
            _print_invariant(system, res)
            return EXIT_NOT_CONVERGED
        alpha = safe_time(system, res.set).alpha
    steps = validate_schedule(args.steps, alpha)
    full = extend_schedule(steps, args.horizon)
    validate_schedule(full, alpha)
    red = reduction_percent(len(full), args.horizon)
    print(f"schedule {steps} is valid for alpha = {alpha} (gaps {gaps(steps)})")
    print(f"repeated over {args.horizon} steps: {len(full)} transmissions instead of "
          f"{args.horizon}: {red:.2f} % fewer")
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    """Certificate of invariance and agreement of the two α methods."""
    system = load_system(args.config)
    res = compute_invariant(system, args)
    if not res.converged:
        _print_invariant(system, res)
        return EXIT_NOT_CONVERGED
    cert = certify_invariance(system, res.set)
    a = _bounded_safe_time(system, res.set, "vertex", args)
    print(f"certificate: {'passed' if cert.passed else 'FAILED'} (largest violation "
          f"{cert.max_violation:.3g}, tol {cert.tol:.1g}, {cert.n_vertices} vertices)")
    if not a.complete:
        print(f"vertex method: {a.reason}: not determined beyond j = {a.last_j}")
        return EXIT_NOT_CONVERGED
    print(f"alpha (vertex method): {a.alpha}{' (capped)' if a.capped else ''}")
    b = _cross_check(system, res.set, a, args)
    agree = _report_cross_check(a, b, _cross_budget(args))
    return 0 if cert.passed and agree else EXIT_CHECK_FAILED


def build_parser() -> argparse.ArgumentParser:
    """The ``aps-offline`` argument parser."""
    p = _Parser(prog="aps-offline", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)

    def common(sp: argparse.ArgumentParser, config_required: bool = True) -> None:
        sp.add_argument("--config", required=config_required, help="system YAML file")
        sp.add_argument("--max-iter", type=int, default=200, help="Pre-set iteration budget")
        sp.add_argument("--time-budget", type=float, default=60.0,
                        help="seconds for the Pre-set iteration, and again for each safe-time "
                             "method (checked inside the steps; a worker is stopped at it)")
        sp.add_argument("--facet-budget", type=int, default=2000,
                        help="largest facet count of a Pre-set iterate")
        sp.add_argument("--memory-budget", type=float, default=2048,
                        help="MiB a computation may allocate beyond its start (default 2048)")
        sp.add_argument("--j-max", type=int, default=20, help="largest horizon j examined")
        sp.add_argument("--progress", action="store_true", help="show iteration progress")
        sp.add_argument("--table", action="store_true",
                        help="the full per-j safe-time table, up to the first empty X_j "
                             "(default: it stops at the first j with X_j != C∞, which fixes α)")

    def cross_check(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--cross-check-budget", type=float, default=5.0,
                        help="seconds for the projection cross-check of α (the paper's "
                             "Algorithm 1, exponential in j; at most --time-budget); where it "
                             "runs out the output says up to which j α was cross-checked; "
                             "0 skips it (default 5)")

    sp = sub.add_parser("reproduce", help="C∞, α, schedules and figures, as in the paper")
    common(sp)
    sp.add_argument("--out", required=True, help="output directory")
    sp.add_argument("--horizon", type=int, default=288, help="steps for the energy figure")
    sp.add_argument("--no-figures", action="store_true")
    cross_check(sp)
    sp.set_defaults(func=cmd_reproduce)
    sp = sub.add_parser("invariant", help="maximal robust control invariant set")
    common(sp)
    sp.add_argument("--json", help="write {H, h} of C∞ to this file")
    sp.set_defaults(func=cmd_invariant)
    sp = sub.add_parser("safe-time", help="safe time α and the per-j table")
    common(sp)
    sp.add_argument("--method", choices=["vertex", "projection", "both"], default="vertex")
    sp.add_argument("--sensor-error", type=_sensor_errors, default=None, metavar="V[,V...]",
                    help="CGM error bounds |v| <= V mg/dL: α(V) with the estimator's error "
                         "set (output feedback)")
    sp.add_argument("--json", default=None, help="with --sensor-error: write the table here")
    sp.set_defaults(func=cmd_safe_time)
    sp = sub.add_parser("schedule", help="validate a transmission schedule")
    common(sp, config_required=False)
    sp.add_argument("--alpha", type=int, help="safe time (else computed from --config)")
    sp.add_argument("--horizon", type=int, default=288)
    sp.add_argument("steps", nargs="+", type=_int_arg, help="transmission steps, e.g. 0 2 4 7 10")
    sp.set_defaults(func=cmd_schedule)
    sp = sub.add_parser("verify", help="invariance certificate and α cross-check")
    common(sp)
    cross_check(sp)
    sp.set_defaults(func=cmd_verify)
    return p


def _int_arg(s: str) -> int:
    try:
        return int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer step") from None


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as one line (``aps-offline: error: ...``), exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"aps-offline: error: {message}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


#: Ranges of the numeric options: (smallest, largest). The memory budget's floor is what the
#: worker's own libraries need (measured: at 128 MiB OpenBLAS cannot start its threads, at
#: 16 MiB scipy cannot be mapped); the time budget's ceiling is a week; the horizons' a
#: million steps (9.5 years at 5 min: a schedule of that length is still a few MB).
FLOAT_RANGES = {"time_budget": (0.0, 7 * 86400.0), "memory_budget": (256.0, 2.0**20)}
INT_RANGES = {"j_max": (1, 10_000), "max_iter": (1, 100_000), "facet_budget": (1, 10**7),
              "horizon": (1, 10**6), "alpha": (1, 10**6)}


def check_args(args: argparse.Namespace) -> None:
    """Refuse out-of-range budgets, horizons and output paths (UsageError, one line, with the
    limits): a NaN budget would disable every comparison with it, an infinite one overflows
    the worker's deadline, a j_max below 1 would report alpha = 0, a horizon of 10^12 steps
    would build a schedule without bound."""
    for name, (lo, hi) in FLOAT_RANGES.items():
        v = getattr(args, name, None)
        ok = v is None or (math.isfinite(v) and (v > 0 if lo == 0 else v >= lo) and v <= hi)
        if not ok:
            rng = f"in (0, {hi:g}]" if lo == 0 else f"in [{lo:g}, {hi:g}]"
            raise UsageError(f"--{name.replace('_', '-')} must be a positive number {rng}, "
                             f"got {v:g}")
    v = getattr(args, "cross_check_budget", None)
    if v is not None and not (math.isfinite(v) and 0 <= v <= FLOAT_RANGES["time_budget"][1]):
        raise UsageError(f"--cross-check-budget must be a number in [0, "
                         f"{FLOAT_RANGES['time_budget'][1]:g}], got {v:g}")
    for name, (lo, hi) in INT_RANGES.items():
        v = getattr(args, name, None)
        if v is not None and not lo <= v <= hi:
            shown = str(v) if len(str(v)) <= 20 else str(v)[:17] + "..."
            raise UsageError(f"--{name.replace('_', '-')} must be an integer in [{lo}, {hi}], "
                             f"got {shown}")
    for name in ("json", "out"):
        v = getattr(args, name, None)
        if v is None:
            continue
        p = Path(v)
        if name == "out" and p.exists() and not p.is_dir():
            raise UsageError(f"--out: {v} exists and is not a directory")
        if name == "json" and p.is_dir():
            raise UsageError(f"--json: {v} is a directory")
        parent = p.parent if name == "json" or not p.exists() else p
        if name == "json" and not parent.is_dir():
            raise UsageError(f"--json: the directory {parent} does not exist")
    steps = getattr(args, "steps", None)
    if isinstance(steps, list):
        hi = INT_RANGES["horizon"][1]
        bad = [s for s in steps if not 0 <= s <= hi]
        if bad:
            shown = str(bad[0]) if len(str(bad[0])) <= 20 else str(bad[0])[:17] + "..."
            raise UsageError(f"steps must be integers in [0, {hi}], got {shown}")


def write_output(path: str | Path, text: str, option: str) -> None:
    """Write an output file; a full disk, a missing directory or no permission is a
    UsageError naming the option (never a traceback, never a reported success)."""
    try:
        with open(path, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        raise UsageError(f"{option}: cannot write {path} ({exc.strerror or exc})") from None


def main(argv: list[str] | None = None) -> int:
    """Entry point; bad input gives one line on stderr and exit code 2."""
    args = build_parser().parse_args(argv)
    try:
        check_args(args)
        return args.func(args)
    except (ConfigError, ScheduleError, UsageError) as exc:
        print(f"aps-offline: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, RuntimeError) as exc:
        # A set computation that cannot go on (a degenerate or lower-dimensional set Qhull
        # refuses, an LP HiGHS cannot solve): one line naming it, as for no convergence.
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"aps-offline: set computation failed: {first}", file=sys.stderr)
        return EXIT_NOT_CONVERGED


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    sys.exit(main())
