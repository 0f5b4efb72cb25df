"""``aps-run``: one run of the node graph; ``aps-run --compare`` is the main job.

``aps-run --config SYSTEM.yaml --scenario FILE --policy POLICY --steps N --seed S
--mode lockstep|realtime --out DIR`` writes ``DIR/summary.json`` (and ``DIR/trace.json``) and
records the run's bag in ``DIR/bag/`` (rosbag2, MCAP; ``--no-bag`` to skip).
``--compare`` runs ``periodic`` and then the chosen policy and prints them side by side.

A virtual patient, hybrid closed loop: ``--config designs/<patient>.yaml`` (a design file from
``aps-design identify``) with a patient scenario, e.g. ``--scenario scenarios/patient_week.yaml``
(meals announced on ``/meal/announcement``): the simglucose patient as the plant, the clinical
controller, the design's pump; the summary adds the consensus glucose metrics and the boluses.
``--composed`` runs every node in this process on one executor (:mod:`aps_bringup.container`)
with the same messages, topics, bag and summary; one process per node stays the default
(fault plans that kill nodes need it).
Exit codes: 0 ok, 2 bad input (a second run on an --out in use too), 1 the run failed (a
node that did not exit with 0 too: the summary is written, the error line names it),
130 / 143 interrupted by SIGINT / SIGTERM (every node stopped, the summary marked
``interrupted``). Everything in --out is owner-only; the key files are removed when the run
ends (``--keep-keys`` leaves them).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from aps_common.params import MAX_STEPS
from aps_common.policy import CLINICAL_RUN_POLICIES, PAPER_POLICIES
from aps_offline.schedule import validate_schedule
from aps_offline.system import ConfigError, load_system

from .harness import HarnessError, RunConfig, run
from .rundir import lock_out_dirs
from .stop import StopSignals

POLICIES = PAPER_POLICIES
#: Policies of a design file as --config (aps_common.policy): the clinical controller's and
#: OpenAPS's oref0 / oref1 (aps_controller.oref_policy).
CLINICAL_POLICIES = CLINICAL_RUN_POLICIES
#: What --policy takes; the run's profile then refuses a policy its file does not take.
POLICY_CHOICES = tuple(dict.fromkeys(POLICIES + CLINICAL_POLICIES))
TABLE_KEYS = ("steps", "alpha", "transmissions", "periodic_transmissions", "reduction_percent",
              "min_gap", "max_gap", "state_violations_total", "fallback_steps", "safety_events",
              "unguaranteed_steps", "glucose_min_mg_dl", "glucose_max_mg_dl", "run_s", "wall_s")
CLINICAL_KEYS = ("tir_70_180_pct", "below_70_pct", "below_54_pct", "above_250_pct", "cv_pct")
FAULT_KEYS = ("faults_injected", "deliveries_outside_U", "rejected_messages",
              "unauthenticated_accepted", "node_restarts", "state_violations",
              "bag_messages_lost")


def progress(label: str):
    from tqdm import tqdm

    bar = tqdm(total=None, desc=f"{label:>15s}", unit="step", file=sys.stderr, leave=True,
               mininterval=0.25)

    def cb(step: int, steps: int) -> None:
        if bar.total is None:
            bar.total = steps
        bar.n = max(step, 0)
        bar.refresh()
        if step >= steps:
            bar.close()

    return cb


def _fmt(v: object) -> str:
    return f"{v:.2f}" if isinstance(v, float) else str(v)


def print_table(runs: dict[str, dict]) -> None:
    """Side-by-side table of run summaries."""
    names = list(runs)
    w = max(14, *(len(n) + 2 for n in names))
    print(f"{'':24s}" + "".join(f"{n:>{w}s}" for n in names))
    for k in TABLE_KEYS:
        print(f"{k:24s}" + "".join(f"{_fmt(runs[n].get(k)):>{w}s}" for n in names))
    if all(runs[n].get("glucose_metrics") for n in names):  # a virtual patient
        for k in CLINICAL_KEYS:
            print(f"{k:24s}" + "".join(f"{_fmt(runs[n]['glucose_metrics'][k]):>{w}s}"
                                       for n in names))
        for k in ("meal_announcements", "bolus_u"):
            print(f"{k:24s}" + "".join(f"{_fmt(runs[n].get(k)):>{w}s}" for n in names))
    for n in names:
        if runs[n].get("faults") not in (None, "none"):
            print(f"faults ({runs[n]['faults']}) in {n}:")
            for k in FAULT_KEYS:
                print(f"  {k:28s} {runs[n].get(k)}")


def build_parser() -> argparse.ArgumentParser:
    """The ``aps-run`` argument parser."""
    p = argparse.ArgumentParser(prog="aps-run", description=__doc__.splitlines()[0])
    p.add_argument("--config", default="offline/configs/paper.yaml", help="system YAML file")
    p.add_argument("--scenario", default="scenarios/paper_day.yaml", help="meal scenario file")
    p.add_argument("--policy", default=None, choices=POLICY_CHOICES,
                   help="default: the fault file's policy, else self-triggered")
    p.add_argument("--faults", default=None, help="fault file (scenarios/faults/*.yaml)")
    p.add_argument("--schedule", default="0,2,4,7,10",
                   help="transmission schedule for --policy schedule (comma-separated)")
    p.add_argument("--steps", type=int, default=288, help="steps of 5 min (288 = one day)")
    p.add_argument("--seed", type=int, default=-1, help="meal seed (-1: the scenario's)")
    p.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    p.add_argument("--sensor-error", type=float, default=0.0, metavar="V",
                   help="linear backend: CGM error bound |v| <= V mg/dL (seeded noise); the "
                        "controller refuses to start if alpha(V) = 0")
    p.add_argument("--rate", type=float, default=600.0,
                   help="realtime speed-up: a 5-min step takes 300/rate wall seconds")
    p.add_argument("--out", default="runs/latest", help="output directory")
    p.add_argument("--compare", action="store_true",
                   help="also run 'periodic' and print both side by side")
    p.add_argument("--no-auth", action="store_true", help="do not authenticate schedules")
    p.add_argument("--viz", action="store_true",
                   help="start the Foxglove bridge with the graph (aps_viz; pair with "
                        "--mode realtime --rate R to watch live)")
    p.add_argument("--viz-host", default="127.0.0.1", help="bridge address (default %(default)s)")
    p.add_argument("--viz-port", type=int, default=8765,
                   help="bridge WebSocket port (0: any free; written to OUT/bridge.port)")
    p.add_argument("--viz-wait-clients", type=int, default=0, metavar="N",
                   help="start the run once N Foxglove clients have subscribed")
    p.add_argument("--no-bag", action="store_true",
                   help="do not record the run's bag (default: DIR/bag, rosbag2 MCAP)")
    p.add_argument("--keep-keys", action="store_true",
                   help="leave the run's key files in --out when it ends (default: removed)")
    p.add_argument("--composed", action="store_true",
                   help="run every node in this process on one executor (aps_bringup."
                        "container) instead of one process per node; not with node kills")
    return p


def validate_args(args: argparse.Namespace) -> list[int]:
    """Check every input of a run before any node starts (one-line errors: ConfigError,
    ScheduleError, FaultError); sets ``args.policy`` and returns the schedule."""
    if not 1 <= args.steps <= MAX_STEPS:
        # A cap, not lazy allocation: the plant draws the whole disturbance sequence up front
        # (seeded, one array) and the monitor keeps one trace row per step.
        raise ConfigError("--steps", f"must be in 1..{MAX_STEPS} (10 years of 5-min steps), "
                          f"got {args.steps}")
    if not math.isfinite(args.sensor_error) or args.sensor_error < 0:
        raise ConfigError("--sensor-error", f"must be a finite number >= 0, got "
                          f"{args.sensor_error}")
    if not math.isfinite(args.rate) or args.rate <= 0:
        raise ConfigError("--rate", f"must be a finite number > 0, got {args.rate}")
    if not 0 <= args.viz_port <= 65535:
        raise ConfigError("--viz-port", f"must be in 0..65535, got {args.viz_port}")
    if args.viz_wait_clients < 0:
        raise ConfigError("--viz-wait-clients", f"must be >= 0, got {args.viz_wait_clients}")
    if not -1 <= args.seed < 2**63:
        raise ConfigError("--seed", f"must be -1 (the scenario's) or in 0..2**63-1, got "
                          f"{args.seed}")
    system = load_system(args.config)
    from aps_offline.design import design_alpha_cap
    from aps_offline.system import read_yaml_mapping

    design_alpha_cap(read_yaml_mapping(args.config)[0], args.config)  # a cap the nodes honour
    from aps_common.profile import resolve, run_profile

    profile = args.profile = run_profile(args.config)
    resolve(profile.scenario_check)(args.scenario, system)
    if args.sensor_error > 0 and not profile.sensor_error_model:
        raise ConfigError("--sensor-error", "not with a design file: the patient's CGM "
                          "has simglucose's own noise model")
    from aps_common.faults import check_plan_for_run, load_fault_plan

    plan = load_fault_plan(args.faults)
    check_plan_for_run(plan, args.steps, system.p)
    if getattr(args, "composed", False) and plan.kills:
        raise ConfigError("--composed", "the fault plan kills nodes, which needs one process "
                          "per node: run without --composed", args.faults)
    args.policy = args.policy or plan.policy or "self-triggered"
    if args.policy not in profile.policies:
        raise ConfigError("policy", f"policy {args.policy!r} is not one of "
                          f"{', '.join(profile.policies)}{profile.policy_note}", args.faults)
    for k in plan.kills:
        if k["node"] in profile.not_restartable:
            raise ConfigError("--faults", profile.not_restartable[k["node"]], args.faults)
    try:
        schedule = [int(s) for s in args.schedule.split(",") if s.strip()]
    except ValueError:
        raise ConfigError("--schedule", f"must be comma-separated integers, got "
                          f"{args.schedule!r}") from None
    if args.policy == "schedule":
        from aps_offline.design import load_design

        validate_schedule(schedule, load_design(args.config).alpha)
    if args.sensor_error > 0:  # the controller would refuse to start: say so first
        from aps_offline.design import load_design
        from aps_offline.output_feedback import safe_time_with_error

        d = load_design(args.config)
        r = safe_time_with_error(d.system, d.C, args.sensor_error)
        if r.alpha < 1:
            raise ConfigError("--sensor-error", (
                f"alpha({args.sensor_error:g} mg/dL) = 0: the {r.estimator} estimator's "
                "error set does not fit C∞, no self-triggered plan is safe (docs/graph.md, "
                "'Output feedback')"))
    return schedule


def check_out_dir(out: Path) -> None:
    """``out`` must be a directory this user can create or write to (not an existing file)."""
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", f"{out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("--out", f"cannot create {out} ({exc.strerror})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ConfigError("--out", f"{out} is not writable")


def run_config(args: argparse.Namespace, schedule: list[int], policy: str | None = None,
               out: Path | None = None) -> RunConfig:
    """The run ``args`` (validated: :func:`validate_args`) ask for, with ``policy`` (default
    the chosen one; another one is ``--compare``'s periodic run, without faults and viz)
    into ``out`` (default ``--out``)."""
    pol = policy or args.policy
    main_run = pol == args.policy
    return RunConfig(system_file=args.config, scenario_file=args.scenario, policy=pol,
                     steps=args.steps, seed=args.seed, mode=args.mode, rate=args.rate,
                     schedule=schedule, out_dir=str(out if out is not None else args.out),
                     authenticate=not args.no_auth, record=not args.no_bag,
                     faults_file=args.faults if main_run else None,
                     sensor_error_mg_dl=args.sensor_error, composed=args.composed,
                     extra_params={"plant": {"backend": args.profile.plant_backend}}
                     if args.profile.plant_backend else {},
                     viz=args.viz and main_run, viz_host=args.viz_host,
                     viz_port=args.viz_port, viz_wait_clients=args.viz_wait_clients,
                     keep_keys=args.keep_keys,
                     # waiting for a person to open Foxglove takes longer than a graph
                     connect_timeout_s=600.0 if args.viz_wait_clients else 60.0)


def report_interrupted(prog: str, summary: dict, steps: int, out: Path) -> None:
    """The stderr line of a run that SIGINT/SIGTERM ended early (``aps-run``, ``aps-start``)."""
    print(f"{prog}: interrupted by {summary['interrupted_by']} at step "
          f"{summary['steps_completed']} of {steps}; summary: {out / 'summary.json'}",
          file=sys.stderr)


def print_results(runs: dict[str, dict], main: str, out: Path) -> None:
    """What a finished run prints: the table of ``runs``, then where the summary of the
    ``main`` policy (in ``out``) and its bag are."""
    print_table(runs)
    print(f"summary: {out / 'summary.json'}")
    if "bag_dir" in runs[main]:
        print(f"bag: {runs[main]['bag_dir']} (messages lost: "
              f"{runs[main]['bag_messages_lost']})")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``aps-run``."""
    args = build_parser().parse_args(argv)
    out = Path(args.out)
    policies: list[str] = []
    with StopSignals() as stop:
        try:
            schedule = validate_args(args)
            policies = ["periodic", args.policy] if args.compare and args.policy != \
                "periodic" else [args.policy]
            outs = {pol: out if pol == args.policy else out.parent / f"{out.name}_{pol}"
                    for pol in policies}
            for d in outs.values():
                check_out_dir(d)
            # Held until the runs end: a second run on the same --out is refused (exit 2)
            # before it touches the first one's keys or results.
            locks = lock_out_dirs(list(outs.values()))
        except (ValueError, HarnessError) as exc:  # ConfigError, OutDirBusy...: one line
            print(f"aps-run: error: {exc}", file=sys.stderr)
            return 2
        with locks:
            results: dict[str, dict] = {}
            for pol in policies:
                cfg = run_config(args, schedule, pol, outs[pol])
                try:
                    results[pol] = run(cfg, on_step=progress(pol), stop=stop)
                except HarnessError as exc:
                    print(f"aps-run: error: {exc}", file=sys.stderr)
                    return 1
                if results[pol]["interrupted"]:
                    report_interrupted("aps-run", results[pol], args.steps, outs[pol])
                    return stop.exit_code
    print_results(results, args.policy, Path(results[args.policy]["out_dir"]))
    failed = failed_nodes(results)
    if failed:  # a node that crashed or was cut at its stop: the run's files may lack its part
        print(f"aps-run: error: {failed}", file=sys.stderr)
        return 1
    return 0


def failed_nodes(results: dict[str, dict]) -> str:
    """The nodes of ``results`` (policy -> summary) whose process did not exit with 0, as
    one line naming each with its exit code and log; empty when every node exited 0."""
    bad = [f"{name} exited with {code} (log: {Path(s['out_dir']) / f'{name}.log'})"
           for s in results.values() for name, code in s.get("exit_codes", {}).items()
           if code != 0]
    return "; ".join(bad)


if __name__ == "__main__":
    sys.exit(main())
