"""Constrained linear systems ``x(t+1) = A x(t) + B u(t) + E w(t)``, ``y(t) = C x(t)``.

Loaded from YAML system files (schema in the README) and validated on load: every problem
is reported as a :class:`ConfigError` naming the field, which the CLIs print as one line.
Units for the paper's model: states and glucose in mg/dL deviation from 110 mg/dL, input in
insulin-rate deviation from basal (model units), disturbance in the model's meal units;
one step is ``sample_time_min`` minutes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .polytope import Polytope

#: Largest YAML file any reader accepts (bytes): system files are ~1 KB, a 30-day scenario
#: well under 1 MB; a bigger file is refused before it is parsed.
MAX_YAML_BYTES = 4 * 1024**2
#: Largest YAML document in nodes with every alias counted as a full copy of its anchor
#: (what a consumer that walks the document visits): stops "billion laughs" alias bombs,
#: whose parsed form is small but expands exponentially.
MAX_YAML_NODES = 1_000_000

#: Largest magnitude of a matrix entry (A, B, E, C, H) and of a bound (lower, upper, h) of a
#: system file. The set computations are LPs solved to a relative tolerance of ~1e-9: with
#: entries beyond these, products such as A^j x overflow or lose every significant digit
#: (A with 1e308 "converged" to a wrong set, 1e200 overflowed in verify).
MAX_MATRIX_ENTRY = 1e6
MAX_BOUND = 1e9
#: Largest state, input or disturbance dimension (a 10^4-state file is a typo or an attack).
MAX_DIM = 1000

#: libyaml's safe loader when PyYAML has it (10-50x faster, same safe types), else PyYAML's.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

#: The model's glucose set point: states are deviations from 110 mg/dL (van Heusden et al.).
GLUCOSE_SETPOINT_MG_DL = 110.0


def glucose_deviation(glucose_mg_dl: float) -> float:
    """Glucose deviation from the set point, y = G - 110 [mg/dL]."""
    return float(glucose_mg_dl) - GLUCOSE_SETPOINT_MG_DL


class ConfigError(ValueError):
    """A system (or scenario) file is malformed; ``str()`` is one line naming the field."""

    def __init__(self, field: str, problem: str, source: str | None = None) -> None:
        self.field, self.problem, self.source = field, problem, source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {problem}")


@dataclass(frozen=True)
class System:
    """A constrained LTI system with polytopic state, input and disturbance sets.

    ``A`` (n x n), ``B`` (n x m), ``E`` (n x p), ``C`` (q x n); ``X``, ``U``, ``W`` are
    polytopes in R^n, R^m, R^p.
    """

    name: str
    sample_time_min: float
    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    C: np.ndarray
    X: Polytope
    U: Polytope
    W: Polytope

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Input dimension."""
        return self.B.shape[1]

    @property
    def p(self) -> int:
        """Disturbance dimension."""
        return self.E.shape[1]

    @property
    def measured_state(self) -> int | None:
        """i if the single output is the state x_i (``C = e_i``, the canonical form), else
        None."""
        C = np.asarray(self.C, dtype=float)
        if C.shape[0] != 1 or np.count_nonzero(C) != 1:
            return None
        i = int(np.flatnonzero(C[0])[0])
        return i if C[0, i] == 1.0 else None

    def glucose(self, x: np.ndarray) -> float:
        """Glucose in mg/dL of state ``x``: set point plus the first output ``C x``."""
        return GLUCOSE_SETPOINT_MG_DL + float((self.C @ np.asarray(x, dtype=float))[0])

    def step(self, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        """One step of the dynamics: ``A x + B u + E w``."""
        return self.A @ x + self.B @ np.atleast_1d(u) + self.E @ np.atleast_1d(w)


def _matrix(doc: dict, key: str, rows: int | None, cols: int | None, src: str | None) -> np.ndarray:
    if key not in doc:
        raise ConfigError(key, "missing key", src)
    val = doc[key]
    if not isinstance(val, list) or not val or not all(isinstance(r, list) for r in val):
        raise ConfigError(key, "must be a non-empty list of rows (a matrix)", src)
    if len(val) > MAX_DIM or any(len(r) > MAX_DIM for r in val):
        raise ConfigError(key, f"more than {MAX_DIM} rows or columns", src)
    M = _numeric(val, key, src)
    if M.ndim != 2:
        raise ConfigError(key, "rows have different lengths", src)
    if rows is not None and M.shape[0] != rows:
        raise ConfigError(key, f"has {M.shape[0]} rows, expected {rows}", src)
    if cols is not None and M.shape[1] != cols:
        raise ConfigError(key, f"has {M.shape[1]} columns, expected {cols}", src)
    return M


def _numeric(val: object, key: str, src: str | None, limit: float = MAX_MATRIX_ENTRY
             ) -> np.ndarray:
    def bad(x: object) -> bool:
        return isinstance(x, bool) or not isinstance(x, (int, float))

    flat = val if not isinstance(val, list) else _flatten(val)
    if any(bad(x) for x in flat):
        raise ConfigError(key, "entries must be numbers", src)
    if any(isinstance(x, int) and abs(x) > limit for x in flat):  # before float(): no overflow
        raise ConfigError(key, f"entries must be in [-{limit:g}, {limit:g}]", src)
    try:
        M = np.array(val, dtype=float)
    except ValueError:
        raise ConfigError(key, "rows have different lengths", src) from None
    if not np.all(np.isfinite(M)):
        raise ConfigError(key, "entries must be finite (no inf or nan)", src)
    if M.size and float(np.max(np.abs(M))) > limit:
        raise ConfigError(key, f"entries must be in [-{limit:g}, {limit:g}]", src)
    return M


def _flatten(val: list) -> list:
    out: list = []
    for v in val:
        out.extend(_flatten(v) if isinstance(v, list) else [v])
    return out


def _vector(spec: dict, key: str, field: str, dim: int, src: str | None) -> np.ndarray:
    if key not in spec:
        raise ConfigError(f"{field}.{key}", "missing key", src)
    val = spec[key]
    if not isinstance(val, list) or any(isinstance(v, list) for v in val):
        raise ConfigError(f"{field}.{key}", "must be a list of numbers", src)
    v = _numeric(val, f"{field}.{key}", src, MAX_BOUND)
    if v.size != dim:
        raise ConfigError(f"{field}.{key}", f"has {v.size} entries, expected {dim}", src)
    return v


def parse_set(doc: dict, field: str, dim: int, src: str | None = None) -> Polytope:
    """A polytope from ``{lower, upper}`` or ``{H, h}``; rejects empty or unbounded sets."""
    if field not in doc:
        raise ConfigError(field, "missing key", src)
    spec = doc[field]
    if not isinstance(spec, dict):
        raise ConfigError(field, "must be a mapping with lower/upper or H/h", src)
    if "lower" in spec or "upper" in spec:
        lo = _vector(spec, "lower", field, dim, src)
        up = _vector(spec, "upper", field, dim, src)
        bad = np.flatnonzero(lo > up)
        if bad.size:
            i = int(bad[0])
            raise ConfigError(field, f"lower[{i}] = {lo[i]:g} > upper[{i}] = {up[i]:g}", src)
        P = Polytope.from_box(lo, up)
    elif "H" in spec or "h" in spec:
        if "H" not in spec:
            raise ConfigError(f"{field}.H", "missing key", src)
        try:
            H = _matrix(spec, "H", None, dim, src)
        except ConfigError as exc:
            raise ConfigError(f"{field}.H", exc.problem, src) from None
        h = _vector(spec, "h", field, H.shape[0], src)
        P = Polytope(H, h)
    else:
        raise ConfigError(field, "needs lower/upper or H/h", src)
    if P.box() is not None:
        return P  # lower <= upper in every coordinate: non-empty and bounded, no LP needed
    if P.is_empty():
        raise ConfigError(field, "the set is empty", src)
    if not P.is_bounded():
        raise ConfigError(field, "the set is unbounded", src)
    return P


def system_from_dict(doc: object, src: str | None = None) -> System:
    """Validate a parsed system document and build the :class:`System`."""
    if not isinstance(doc, dict):
        raise ConfigError("<top>", "the file must be a YAML mapping", src)
    name = doc.get("name", "system")
    if not isinstance(name, str):
        raise ConfigError("name", "must be a string", src)
    ts = doc.get("sample_time_min", 5)
    if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not 0 < ts <= 1440:
        raise ConfigError("sample_time_min", "must be a number in (0, 1440] (minutes)", src)
    A = _matrix(doc, "A", None, None, src)
    n = A.shape[0]
    if A.shape[1] != n:
        raise ConfigError("A", f"must be square, got {A.shape[0]}x{A.shape[1]}", src)
    B = _matrix(doc, "B", n, None, src)
    E = _matrix(doc, "E", n, None, src)
    if E.shape[1] == 0:
        raise ConfigError("E", "needs at least one column (a zero column with disturbance "
                          "bounds [0, 0] means no disturbance)", src)
    C = _matrix(doc, "C", None, n, src)
    X = parse_set(doc, "state", n, src)
    U = parse_set(doc, "input", B.shape[1], src)
    W = parse_set(doc, "disturbance", E.shape[1], src)
    return System(name, float(ts), A, B, E, C, X, U, W)


def read_capped(path: str | Path, limit: int = MAX_YAML_BYTES) -> tuple[str, str]:
    """``(text, source name)`` of a UTF-8 text file of at most ``limit`` bytes.

    Only ``limit + 1`` bytes are ever read, so ``/dev/zero`` or a 40 MB file costs no more
    than a file at the limit. Problems are ConfigErrors that never quote the file's content.
    """
    path = Path(path)
    src = str(path)
    try:
        with path.open("rb") as f:
            raw = f.read(limit + 1)
    except OSError as exc:
        raise ConfigError("<file>", f"cannot read ({exc.strerror or exc})", src) from None
    if len(raw) > limit:
        raise ConfigError("<file>", f"larger than the limit of {limit} bytes", src)
    try:
        return raw.decode("utf-8"), src
    except UnicodeDecodeError:
        raise ConfigError("<file>", "not a text file (invalid UTF-8)", src) from None


def parse_yaml(text: str, src: str = "<yaml>") -> object:
    """Parse YAML text with the caps of :func:`read_yaml` (size, alias expansion, nesting,
    safe types only); problems are ConfigErrors naming ``src``, never quoting the text."""
    if len(text) > MAX_YAML_BYTES:
        raise ConfigError("<file>", f"larger than the limit of {MAX_YAML_BYTES} bytes", src)
    loader = None
    try:
        loader = _LOADER(text)  # PyYAML's pure reader checks the characters here already
        node = loader.get_single_node()
        if node is not None:
            size = _expanded_size(node, {}, MAX_YAML_NODES)
            if size > MAX_YAML_NODES:
                raise ConfigError("<yaml>", f"expands to more than {MAX_YAML_NODES} nodes "
                                  "(aliases count as copies)", src)
        return None if node is None else loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError("<yaml>", f"not valid YAML{line}", src) from None
    except RecursionError:
        raise ConfigError("<yaml>", "nested too deeply", src) from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml(path: str | Path) -> tuple[object, str, str]:
    """Read a YAML file: ``(document, text, source name)``; problems are ConfigErrors.

    The one YAML reader of the project. Refused with a ConfigError: files larger than
    :data:`MAX_YAML_BYTES` (only that much is read), invalid UTF-8, invalid YAML, and
    documents that expand to more than :data:`MAX_YAML_NODES` nodes through aliases or are
    nested too deeply. Only YAML's safe types are constructed.
    """
    text, src = read_capped(path)
    return parse_yaml(text, src), text, src


def _expanded_size(node: yaml.Node, memo: dict[int, int], limit: int) -> int:
    """Nodes of ``node`` with aliases expanded (shared nodes counted at every use).

    Memoized per node, so the cost is linear in the parsed (unexpanded) document; sums
    stop growing once past ``limit``.
    """
    key = id(node)
    if key in memo:
        return memo[key]
    total = 1
    if isinstance(node, yaml.SequenceNode):
        children = node.value
    elif isinstance(node, yaml.MappingNode):
        children = [c for pair in node.value for c in pair]
    else:
        children = []
    for c in children:
        total += _expanded_size(c, memo, limit)
        if total > limit:
            break
    memo[key] = total
    return total


def read_yaml_mapping(path: str | Path) -> tuple[dict, str, str]:
    """:func:`read_yaml` for files whose top level must be a mapping."""
    doc, text, src = read_yaml(path)
    if not isinstance(doc, dict):
        raise ConfigError("<top>", "the file must be a YAML mapping", src)
    return doc, text, src


def load_system(path: str | Path) -> System:
    """Read and validate a YAML system file."""
    doc, _, src = read_yaml(path)
    return system_from_dict(doc, src)
