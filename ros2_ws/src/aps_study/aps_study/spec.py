"""Study files: a YAML grid of runs, validated and expanded into tasks.

A study file names a ``model`` and lists the axes of the grid; any axis may be a scalar or a
list, and the tasks are the Cartesian product::

    name: loss_sweep
    model: linear            # linear (the paper's model), patient (aps-cohort's loop on
                             # simglucose), clinical (aps-study's clinical controller)
    graph: true              # one run of the ROS 2 node graph per task (linear model only)
    system: ../offline/configs/paper.yaml      # linear, patient (default: the repository's)
    designs: ../designs                        # clinical (default: the repository's)
    scenario: ../scenarios/paper_day.yaml      # or a list
    patients: all            # patient, clinical: all, a group, a name, or a list of these
    policies: [periodic, self-triggered, loss-tolerant]
    days: 1                  # or a list; steps = round(days * 288)
    seeds: [1, 2, 3]         # -1: the scenario's seed
    faults: [null, ../scenarios/faults/loss10.yaml]   # fault files (graph only)
    loss: [0, 0.1, 0.2]      # per-link loss on all three links (graph only; fault seed = seed)
    options: {estimator: [kalman, exact]}            # scenario options, values may be lists
    controller: {tail_steps: [0, 2]}                 # controller parameters, idem
    baseline: periodic       # paired differences in the report (default: first policy)
    traces: true             # write DIR/traces/<key>.json

Relative paths are relative to the study file's directory. Every file a task needs is read
here and travels inside the task (workers need no shared filesystem); the task's key is a
SHA-256 of its full content (file texts included), the code version and the seed.
"""

from __future__ import annotations

import hashlib
import importlib.util
import itertools
import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import yaml

MODELS = ("linear", "patient", "clinical")
POLICIES = {"linear": ("periodic", "self-triggered", "loss-tolerant", "adaptive"),
            "patient": ("periodic", "self-triggered", "loss-tolerant"),
            "clinical": ("periodic", "self-triggered", "adaptive", "bb", "basal")}


def _policy_ok(model: str, policy) -> bool:
    """Is ``policy`` one of ``model``'s (the clinical model also takes every fixed-K)?"""
    if not isinstance(policy, str):
        return False
    if model == "clinical":
        from .clinical import valid_policy

        return valid_policy(policy)
    return policy in POLICIES[model]


#: Scenario options per model: name -> (type, check, what the check needs)
OPTIONS: dict[str, dict[str, tuple[type, str]]] = {
    "linear": {"estimator": (str, "one of exact, kalman, deadbeat"),
               "sensor_error_mg_dl": (float, "a finite number >= 0"),
               "feedback": (str, "output or state")},
    "patient": {"estimator": (str, "kalman or deadbeat"),
                "max_basal_multiple": (float, "a finite number > 0"),
                "gain_safety_factor": (float, "a finite number > 0")},
    "clinical": {"announce": (bool, "true or false")},
}
_CHOICES = {"estimator": {"linear": ("exact", "kalman", "deadbeat"),
                          "patient": ("kalman", "deadbeat")},
            "feedback": {"linear": ("output", "state")}}
#: Controller parameters of the linear model's Controller (the clinical model takes
#: aps_controller.clinical_decision.ClinicalSettings fields; the patient model none).
LINEAR_CONTROLLER = {"adaptive_max": int, "rho": float, "tail_steps": int,
                     "schedule_copies": int}
KEYS = {"name", "model", "graph", "system", "designs", "scenario", "patients", "policies",
        "days", "seeds", "faults", "loss", "options", "controller", "baseline", "traces",
        "description"}
LINKS = ("cgm_to_controller", "controller_to_pump", "controller_to_cgm")
STEPS_PER_DAY = 288
#: Largest grid a study file may expand to (``aps-study run --max-tasks`` changes it): the
#: product of the axes is computed and refused before anything is expanded or read.
MAX_TASKS = 100_000
#: Longest run a task may ask for (days; one patient-year), and the largest seed (numpy's).
MAX_DAYS = 366
MAX_SEED = 2**32 - 1
#: Largest value of an integer controller parameter (horizons, copies: all far below).
MAX_CONTROLLER_INT = 10_000
#: The packages whose source makes up the code version (hashed, so no git is needed): the
#: code that computes a row. Of aps_study only the modules that run a task count (the engine,
#: the dataset and the report do not change a result).
CODE_PACKAGES = ("aps_offline", "aps_common", "aps_plant", "aps_cgm", "aps_controller",
                 "aps_pump", "aps_bringup")
CODE_MODULES = ("aps_study/tasks.py", "aps_study/cohort.py", "aps_study/clinical.py")


class StudyError(ValueError):
    """A bad study file: the message is one line naming the file and the problem."""


@dataclass
class Study:
    """A validated study: its tasks (each a plain dict, the unit of work) and settings."""

    name: str
    model: str
    graph: bool
    baseline: str
    traces: bool
    tasks: list[dict] = field(default_factory=list)
    source: str = ""


@lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 (16 hex digits) of the source that computes a task's row
    (:data:`CODE_PACKAGES`, :data:`CODE_MODULES`) and simglucose's version: results of
    different code never share a key."""
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256()
    for pkg in CODE_PACKAGES:
        spec = importlib.util.find_spec(pkg)
        if spec is None or not spec.submodule_search_locations:
            h.update(f"{pkg}:missing".encode())
            continue
        root = Path(next(iter(spec.submodule_search_locations)))
        for f in sorted(root.rglob("*.py")):
            h.update(f"{pkg}/{f.relative_to(root)}".encode())
            h.update(f.read_bytes())
    here = Path(__file__).resolve().parent
    for m in CODE_MODULES:
        h.update(m.encode())
        h.update((here / Path(m).name).read_bytes())
    try:
        h.update(version("simglucose").encode())
    except PackageNotFoundError:
        h.update(b"simglucose:missing")
    return h.hexdigest()[:16]


def task_key(task: dict) -> str:
    """The content hash of a task: its full config (file texts included), code version, seed."""
    body = {k: v for k, v in task.items() if k not in ("key", "label")}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:24]


def _list(v) -> list:
    return list(v) if isinstance(v, list) else [v]


def _grid(d: dict) -> list[dict]:
    """The product of a mapping whose values may be lists: [{name: value}, ...]."""
    names = sorted(d)
    return [dict(zip(names, combo)) for combo in itertools.product(*(_list(d[n]) for n in names))]


def _number(where: str, v, integer: bool = False, minimum: float | None = None,
            maximum: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (
            isinstance(v, float) and not math.isfinite(v)) or (integer and int(v) != v):
        raise StudyError(f"{where}: must be a finite {'integer' if integer else 'number'}, "
                         f"got {_short(v)}")
    if minimum is not None and v < minimum:
        raise StudyError(f"{where}: must be >= {minimum:g}, got {_short(v)}")
    if maximum is not None and v > maximum:
        raise StudyError(f"{where}: must be <= {maximum:g}, got {_short(v)}")
    return int(v) if integer else float(v)


def _short(v: object) -> str:
    """``repr(v)`` cut to 40 characters (a 400-digit integer or a long list stays one short
    line)."""
    r = repr(v)
    return r if len(r) <= 40 else r[:37] + "..."


def grid_size(doc: dict, n_patients: int = 1) -> int:
    """Tasks a study document expands to: the product of its axes' lengths (the options and
    controller mappings multiply by each of their lists), without expanding anything."""
    n = n_patients
    for key, default in (("scenario", None), ("policies", None), ("days", 1), ("seeds", -1),
                         ("faults", None), ("loss", None)):
        n *= max(len(_list(doc.get(key, default))), 1)
    for key in ("options", "controller"):
        sub = doc.get(key) or {}
        if isinstance(sub, dict):
            for v in sub.values():
                n *= max(len(_list(v)), 1)
    return n


def load_study(path: str | Path, max_tasks: int = MAX_TASKS) -> Study:
    """Read, validate and expand ``path``; raises :class:`StudyError` (one line)."""
    from aps_offline.system import ConfigError, parse_yaml, read_capped

    path = Path(path)
    try:
        text, src = read_capped(path)
        doc = parse_yaml(text, src)
    except ConfigError as exc:
        raise StudyError(str(exc)) from None
    if not isinstance(doc, dict):
        raise StudyError(f"{path}: must be a mapping of study settings")
    return expand(doc, path.parent, str(path), text, max_tasks)


def _read(where: str, base: Path, p) -> tuple[str, str]:
    """(file name, text) of a path given in a study file (capped like every YAML input;
    errors name the path, never the content)."""
    from aps_offline.system import ConfigError, read_capped

    if not isinstance(p, str) or not p:
        raise StudyError(f"{where}: must be a file path, got {p!r}")
    f = (base / p) if not Path(p).is_absolute() else Path(p)
    try:
        return f.name, read_capped(f)[0]
    except ConfigError as exc:
        raise StudyError(f"{where}: {p}: {exc.problem}") from None


def expand(doc: dict, base: Path, name: str = "study", text: str = "",
           max_tasks: int = MAX_TASKS) -> Study:
    """Validate a parsed study document and expand it into tasks (paths relative to base);
    a grid of more than ``max_tasks`` tasks is refused before it is expanded."""
    from aps_offline.system import ConfigError

    from .paths import repo_root

    unknown = sorted(set(doc) - KEYS)
    if unknown:
        raise StudyError(f"{name}: unknown key {unknown[0]!r} (known: {', '.join(sorted(KEYS))})")
    sname = doc.get("name")
    if not isinstance(sname, str) or not sname:
        raise StudyError(f"{name}: 'name' must be a non-empty string")
    model = doc.get("model")
    if model not in MODELS:
        raise StudyError(f"{name}: 'model' must be one of {', '.join(MODELS)}, got {model!r}")
    graph = doc.get("graph", False)
    if not isinstance(graph, bool):
        raise StudyError(f"{name}: 'graph' must be true or false")
    if graph and model != "linear":
        raise StudyError(f"{name}: 'graph: true' runs the node graph on the linear model only "
                         f"(model {model!r} runs in-process)")
    traces = doc.get("traces", True)
    if not isinstance(traces, bool):
        raise StudyError(f"{name}: 'traces' must be true or false")
    policies = _list(doc.get("policies"))
    if not policies or any(not _policy_ok(model, p) for p in policies):
        more = " or fixed-K (K = 2..12)" if model == "clinical" else ""
        raise StudyError(f"{name}: 'policies' must be a list among "
                         f"{', '.join(POLICIES[model])}{more} for model {model}")
    baseline = doc.get("baseline", policies[0])
    if baseline not in policies:
        raise StudyError(f"{name}: 'baseline' {baseline!r} is not among the policies")
    if model != "linear" and "patients" in doc:
        from aps_plant.patient import select_patients

        try:
            n_patients = len(select_patients(",".join(str(p) for p in _list(doc["patients"]))))
        except ValueError as exc:
            raise StudyError(f"{name}: {exc}") from None
    else:
        n_patients = 1 if model == "linear" else 30
    size = grid_size(doc, max(n_patients, 1))
    if size > max_tasks:
        raise StudyError(f"{name}: the grid has {size} tasks, more than the limit of "
                         f"{max_tasks} (aps-study run --max-tasks N raises it)")
    days = [_number(f"{name}: 'days'", d, minimum=1 / STEPS_PER_DAY, maximum=MAX_DAYS)
            for d in _list(doc.get("days", 1))]
    seeds = [_number(f"{name}: 'seeds'", s, integer=True, minimum=-1, maximum=MAX_SEED)
             for s in _list(doc.get("seeds", -1))]
    # Scenario files, each read and checked with the model's own loader.
    if "scenario" not in doc:
        raise StudyError(f"{name}: 'scenario' is required (a scenario file or a list)")
    sc_paths = _list(doc["scenario"])
    scenarios = [_read(f"{name}: 'scenario'", base, s) for s in sc_paths]
    files: dict[str, str] = {}
    patients: list[str | None] = [None]
    sys_path = doc.get("system", str(repo_root() / "offline" / "configs" / "paper.yaml"))
    try:
        if model in ("linear", "patient"):
            files["system"] = _read(f"{name}: 'system'", base, sys_path)[1]
            try:
                _check_system(files["system"], model)
            except ConfigError as exc:
                raise _file_error(f"{name}: 'system'", base, sys_path, exc) from None
        elif "system" in doc:
            raise StudyError(f"{name}: 'system' is for the linear and patient models")
        if model == "linear":
            if "patients" in doc:
                raise StudyError(f"{name}: 'patients' is for the patient and clinical models")
        else:
            from aps_plant.patient import select_patients

            spec = doc.get("patients", "all")
            patients = select_patients(",".join(str(p) for p in _list(spec)))
            if not patients:
                raise StudyError(f"{name}: 'patients' selects nobody")
        for (sc_name, sc_text), sc_path in zip(scenarios, sc_paths):
            try:
                _check_scenario(sc_name, sc_text, model, files.get("system"))
            except ConfigError as exc:
                raise _file_error(f"{name}: 'scenario'", base, sc_path, exc) from None
    except ConfigError as exc:
        raise StudyError(f"{name}: {exc}") from None
    except ValueError as exc:
        if isinstance(exc, StudyError):
            raise
        raise StudyError(f"{name}: {exc}") from None
    designs: dict[str, str] = {}
    if model == "clinical":
        ddir = doc.get("designs", str(repo_root() / "designs"))
        for p in patients:
            designs[p] = _read(f"{name}: 'designs'", base,
                               str(Path(ddir) / (p.replace("#", "") + ".yaml")))[1]
    elif "designs" in doc:
        raise StudyError(f"{name}: 'designs' is for the clinical model")
    faults: list[tuple[str, str | None]] = []
    for f in _list(doc.get("faults", None)):
        faults.append(("", None) if f is None else _read(f"{name}: 'faults'", base, f))
    losses = [_number(f"{name}: 'loss'", v, minimum=0.0) for v in _list(doc["loss"])] \
        if "loss" in doc else [None]
    if any(v is not None and v > 1 for v in losses):
        raise StudyError(f"{name}: 'loss' is a fraction per link in [0, 1]")
    if not graph and (any(t for _, t in faults) or losses != [None]):
        raise StudyError(f"{name}: 'faults' and 'loss' act on the node graph's links: they "
                         "need 'graph: true'")
    if losses != [None] and any(t for _, t in faults):
        raise StudyError(f"{name}: give either 'faults' or 'loss', not both")
    options = doc.get("options", {}) or {}
    if not isinstance(options, dict):
        raise StudyError(f"{name}: 'options' must be a mapping")
    for k in options:
        if k not in OPTIONS[model]:
            raise StudyError(f"{name}: unknown option {k!r} for model {model} (known: "
                             f"{', '.join(OPTIONS[model])})")
    option_sets = _grid(options)
    for o in option_sets:
        for k, v in o.items():
            _check_option(name, model, k, v)
    controller = doc.get("controller", {}) or {}
    if not isinstance(controller, dict):
        raise StudyError(f"{name}: 'controller' must be a mapping")
    controller_sets = _grid(controller)
    for c in controller_sets:
        _check_controller(name, model, c)
    tasks = []
    cv = code_version()
    for (sc_name, sc_text), pat, pol, d, seed, (f_name, f_text), loss, opt, ctl in \
            itertools.product(scenarios, patients, policies, days, seeds, faults, losses,
                              option_sets, controller_sets):
        steps = round(d * STEPS_PER_DAY)
        if loss is not None:
            f_name = f"loss{100 * loss:g}"
            f_text = yaml.safe_dump({"name": f_name, "seed": max(seed, 0),
                                     "links": {k: {"loss": loss} for k in LINKS}})
        if graph and f_text:
            _check_faults(name, f_name, f_text, steps)
        task = {"model": model, "graph": graph, "policy": pol, "patient": pat,
                "days": steps / STEPS_PER_DAY, "steps": steps, "seed": seed,
                "scenario": sc_name, "fault": f_name, "loss": loss, "options": opt,
                "controller": ctl, "traces": traces, "code_version": cv,
                "files": {**files, "scenario": sc_text, "fault": f_text,
                          "design": designs.get(pat) if pat else None}}
        task["key"] = task_key(task)
        tasks.append(task)
    keys = {t["key"] for t in tasks}
    if len(keys) != len(tasks):
        raise StudyError(f"{name}: the grid repeats a task (the same axis value twice?)")
    return Study(sname, model, graph, baseline, traces, tasks, text)


def _file_error(where: str, base: Path, p: str, exc) -> StudyError:
    """A loader's ConfigError about a file the study names, as a StudyError naming the path
    as the study gives it. The details (a key, a value) are shown only for files inside the
    study's directory or the repository: a study file naming ``/etc/...`` or ``~/.ssh/...``
    must not print that file's content (its first key) back."""
    from .clinical import repo_root

    f = ((base / p) if not Path(p).is_absolute() else Path(p)).resolve()
    trusted = any(f.is_relative_to(d.resolve()) for d in (base, repo_root()))
    if trusted:
        return StudyError(f"{where}: {p}: {exc.field}: {exc.problem}")
    return StudyError(f"{where}: {p}: not a valid file of its kind (details not shown for a "
                      "file outside the study's directory and the repository)")


def _check_system(text: str, model: str) -> None:
    import tempfile

    from aps_offline.system import load_system

    with tempfile.NamedTemporaryFile("w", suffix=".yaml") as f:
        f.write(text)
        f.flush()
        system = load_system(f.name)
    if model == "patient":
        from aps_plant import mapping

        mapping.check_vh_structure(system.A, system.B, system.C)


def _check_scenario(sc_name: str, text: str, model: str, system_text: str | None) -> None:
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".yaml") as f:
        f.write(text)
        f.flush()
        if model == "linear":
            from aps_offline.system import load_system
            from aps_plant.scenario import check_scenario_for_system, load_scenario

            with tempfile.NamedTemporaryFile("w", suffix=".yaml") as g:
                g.write(system_text or "")
                g.flush()
                check_scenario_for_system(load_scenario(f.name), load_system(g.name))
        else:
            from aps_plant.patient import load_patient_scenario

            load_patient_scenario(f.name)


def _check_faults(name: str, f_name: str, text: str, steps: int) -> None:
    import tempfile

    from aps_common.faults import load_fault_plan

    with tempfile.NamedTemporaryFile("w", suffix=".yaml") as f:
        f.write(text)
        f.flush()
        try:
            load_fault_plan(f.name)
        except ValueError as exc:
            raise StudyError(f"{name}: fault file {f_name}: {exc}") from None


def _check_option(name: str, model: str, k: str, v) -> None:
    typ, what = OPTIONS[model][k]
    where = f"{name}: option {k!r}"
    if typ is bool:
        if not isinstance(v, bool):
            raise StudyError(f"{where}: must be {what}, got {v!r}")
    elif typ is float:
        _number(where, v, minimum=0.0, maximum=1e4)
        if k != "sensor_error_mg_dl" and not v > 0:
            raise StudyError(f"{where}: must be {what}, got {v!r}")
    elif v not in _CHOICES.get(k, {}).get(model, ()):
        raise StudyError(f"{where}: must be {what}, got {v!r}")


def _check_controller(name: str, model: str, c: dict) -> None:
    if model == "patient" and c:
        raise StudyError(f"{name}: 'controller' parameters are for the linear and clinical "
                         "models")
    if model == "linear":
        for k, v in c.items():
            if k not in LINEAR_CONTROLLER:
                raise StudyError(f"{name}: unknown controller parameter {k!r} (known: "
                                 f"{', '.join(LINEAR_CONTROLLER)})")
            integer = LINEAR_CONTROLLER[k] is int
            _number(f"{name}: controller {k!r}", v, integer=integer, minimum=0.0,
                    maximum=MAX_CONTROLLER_INT if integer else 1e6)
    elif model == "clinical":
        from aps_controller.clinical_decision import ClinicalSettings

        try:
            ClinicalSettings(**c)
        except TypeError as exc:
            raise StudyError(f"{name}: 'controller' is not valid ClinicalSettings ({exc})") \
                from None
