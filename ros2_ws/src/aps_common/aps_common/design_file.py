"""Which kind of design a node's ``system_file`` is: the paper's system file, or a patient's
design file (``aps-design identify``: identified model, robust system z = (e, r), pump, basal),
which switches the graph to clinical units (temp basal [U/h above basal] and bolus [U]).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

#: Largest basal rate of a design file [U/h] (adult basal rates are ~0.5-2 U/h).
MAX_BASAL_U_PER_H = 50.0


@dataclass(frozen=True)
class ClinicalDesignInfo:
    """What the plant and the pump need from a patient's design file."""

    patient: str
    basal_u_per_h: float
    pump: str
    tdi_u_per_day: float = float("nan")  # total daily insulin (the pump's bolus limits)


def clinical_design_info(path: str | Path) -> ClinicalDesignInfo | None:
    """The patient, basal and pump of a design file; None for a plain system file. A design
    file with those entries missing or malformed is a ConfigError (one line)."""
    from aps_offline.system import ConfigError, read_yaml_mapping

    doc, _, src = read_yaml_mapping(path)
    if not isinstance(doc.get("identified"), dict):
        return None
    pat = doc.get("patient")
    try:
        info = ClinicalDesignInfo(str(pat["name"]), float(pat["basal_u_per_h"]),
                                  str(pat.get("pump", "Insulet")),
                                  float(pat.get("tdi_u_per_day", float("nan"))))
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        what = f"missing {exc}" if isinstance(exc, KeyError) else type(exc).__name__
        raise ConfigError("patient", f"not a design file ({what})", src) from None
    if not 0 < info.basal_u_per_h <= MAX_BASAL_U_PER_H:  # also NaN
        raise ConfigError("patient.basal_u_per_h", f"must be in (0, {MAX_BASAL_U_PER_H:g}] U/h",
                          src)
    return info
