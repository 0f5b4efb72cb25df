"""The run profile: what differs between the paper's run and a patient's clinical run, decided
once from the system or design file (:func:`run_profile`) and asked everywhere else.

A profile answers, for its kind of run:

* which controller decides (:attr:`RunProfile.controller`, the ``module:Class`` the
  controller node builds, as :data:`aps_common.topology.NODE_CLASSES` names node classes) and
  which policies it takes (:attr:`RunProfile.policies`);
* what one step's input is: its dimension and its set U, for the pump and the monitor
  (:meth:`RunProfile.input_dim`, :meth:`RunProfile.input_set`), and which channel is a bolus;
* what each node's parameters add (:meth:`RunProfile.tune_params`: the CGM's sleep cap, the
  controller's meal mode, the plant's backend);
* who waits for whom in lockstep (:meth:`RunProfile.lockstep_needs`), on the one topology of
  :mod:`aps_common.topology`;
* which nodes a fault plan may kill and restart, which scenario it runs, the patient.

:data:`PROFILES` lists the kinds, tried in order: a third kind is one more class here (and
its controller class, if it has its own). Code of the packages above this one is named by
``module:attr`` and imported only when asked (:func:`resolve`), so that this module stays at
the bottom of the layers.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from .design_file import ClinicalDesignInfo, clinical_design_info
from .policy import CLINICAL_ADAPTIVE_MAX, CLINICAL_RUN_POLICIES, PAPER_POLICIES, base, fixed_k
from .topology import PROXY_NEEDS, graph_for


def resolve(ref: str) -> Any:
    """The object a ``module:attr`` reference names (imported now)."""
    mod, _, attr = ref.partition(":")
    return getattr(importlib.import_module(mod), attr)


@dataclass(frozen=True)
class PaperProfile:
    """The paper's run: its linear model, the robust controller with its estimator."""

    system_file: str
    name: ClassVar[str] = "paper"
    #: The decision side the controller node runs (aps_controller).
    controller: ClassVar[str] = "aps_controller.paper_side:PaperSide"
    policies: ClassVar[tuple[str, ...]] = PAPER_POLICIES
    #: What a refused policy's message adds (which file takes these policies).
    policy_note: ClassVar[str] = (" (the paper's model; fixed-K, +guard and oref policies "
                                  "need a patient's design file)")
    #: Checks a scenario file for this run: ``(path, system)`` -> None or a ConfigError.
    scenario_check: ClassVar[str] = "aps_plant.scenario:check_scenario_file"
    #: Nodes whose kill the run refuses (they cannot resume yet): the refusal.
    not_restartable: ClassVar[dict[str, str]] = {}
    #: The CGM error model is this run's (``--sensor-error``); else the patient's own.
    sensor_error_model: ClassVar[bool] = True
    #: Index of the bolus channel of a delivered input (None: no bolus channel).
    bolus_channel: ClassVar[int | None] = None
    #: The plant's backend this kind of run needs (None: the run's choice).
    plant_backend: ClassVar[str | None] = None

    @classmethod
    def from_file(cls, path: str | Path) -> PaperProfile | None:
        """The profile of ``path`` if it is this kind of run's file, else None (the paper's
        takes any system file)."""
        return cls(str(path))

    @property
    def patient(self) -> ClinicalDesignInfo | None:
        """The design's patient (None: the paper's model is the plant)."""
        return None

    @property
    def band_mg_dl(self) -> tuple[float, float] | None:
        """The glucose band a sleeping CGM is judged on (None: not a patient's run)."""
        return None

    def input_dim(self, system: Any) -> int:
        """Inputs per step of a schedule and a delivery report."""
        return int(system.m)

    def input_set(self, system: Any) -> Any:
        """U of one step's delivered input (a Polytope)."""
        return system.U

    def lockstep_needs(self) -> dict[str, tuple[tuple[str, int], ...]]:
        """Whom each node waits for before its step t: (upstream, offset) pairs, the upstream
        having finished step t + offset (a dead node's stand-in follows them too)."""
        return dict(PROXY_NEEDS)

    def graph(self, mode: str, **kw: Any) -> dict[str, dict[str, list[str]]]:
        """The run's graph (:func:`aps_common.topology.graph_for`)."""
        return graph_for(mode, **kw)

    def cgm_max_sleep_steps(self, policy: str, ctrl: dict) -> int | None:
        """The longest sleep the CGM must accept for ``policy`` (None: the design's α):
        adaptive's τ(x) may exceed α (for that state a longer plan is robust), up to the
        controller's cap ``adaptive_max`` (default α + 2)."""
        if policy != "adaptive":
            return None
        from aps_offline.design import load_design

        return int(ctrl.get("adaptive_max", 0)) or load_design(self.system_file).alpha + 2

    def _sleep_cap(self, params: dict[str, dict], policy: str) -> None:
        """The CGM's ``max_sleep_steps`` for ``policy``, unless the run set it."""
        if "max_sleep_steps" not in params["cgm"]:
            cap = self.cgm_max_sleep_steps(policy, params["controller"])
            if cap is not None:
                params["cgm"]["max_sleep_steps"] = cap

    def tune_params(self, params: dict[str, dict], policy: str, scenario_file: str) -> None:
        """What this kind of run adds to the nodes' parameters (set only where the run did
        not set them)."""
        self._sleep_cap(params, policy)
        plant, ctrl = params["plant"], params["controller"]
        if "estimator" in plant:  # the estimator moved to the controller (a plant option once)
            ctrl.setdefault("estimator", plant.pop("estimator"))
        if plant.get("backend") == "simglucose":  # a virtual patient: noisy CGM, model error
            ctrl.setdefault("estimator", "kalman")
            params["pump"].setdefault("infusion_limits", resolve(
                "aps_plant.patient:infusion_limits_param")(self.system_file, plant))


@dataclass(frozen=True)
class ClinicalProfile(PaperProfile):
    """A patient's design file (``aps-design identify``): the simglucose patient, the
    clinical controller (or oref), two-channel inputs (temp basal [U/h above basal], bolus
    [U]) through the design's pump, meal announcements the controller waits for."""

    info: ClinicalDesignInfo | None = None
    name: ClassVar[str] = "clinical"
    controller: ClassVar[str] = "aps_controller.clinical_side:ClinicalSide"
    policies: ClassVar[tuple[str, ...]] = CLINICAL_RUN_POLICIES
    policy_note: ClassVar[str] = " (a design file)"
    scenario_check: ClassVar[str] = "aps_plant.patient:check_patient_scenario_file"
    not_restartable: ClassVar[dict[str, str]] = {
        "controller": "controller kills need the paper's controller: the clinical controller "
                      "cannot resume after a restart yet"}
    sensor_error_model: ClassVar[bool] = False
    bolus_channel: ClassVar[int | None] = 1
    plant_backend: ClassVar[str | None] = "simglucose"

    @property
    def patient(self) -> ClinicalDesignInfo | None:
        return self.info

    @property
    def band_mg_dl(self) -> tuple[float, float] | None:
        from aps_offline.system import read_yaml_mapping

        doc = read_yaml_mapping(self.system_file)[0]
        return tuple(float(v) for v in (doc.get("design") or {}).get("band_mg_dl", (70, 250)))

    def input_dim(self, system: Any) -> int:
        return 2

    def input_set(self, system: Any) -> Any:
        from aps_common.pump_model import PumpModel, clinical_input_set

        return clinical_input_set(system.U, PumpModel.named(self.info.pump),
                                  system.sample_time_min)

    def lockstep_needs(self) -> dict[str, tuple[tuple[str, int], ...]]:
        # The controller also waits for the plant's step t: its meal announcements.
        needs = super().lockstep_needs()
        needs["controller"] = (*needs["controller"], ("plant", 0))
        return needs

    def cgm_max_sleep_steps(self, policy: str, ctrl: dict) -> int | None:
        """adaptive (with or without the guard): the clinical controller's default τ(z) cap
        (ClinicalSettings.adaptive_max); fixed-K: K (the CGM caps every sleep at its clinical
        limit, 12 steps, whatever is asked); periodic: 1; self-triggered (with or without the
        guard, whose sleeps outside C∞ are at most α too): the design's α."""
        if base(policy) == "adaptive":
            return CLINICAL_ADAPTIVE_MAX
        return fixed_k(policy)

    def tune_params(self, params: dict[str, dict], policy: str, scenario_file: str) -> None:
        # The clinical controller's meal mode is the patient's (the scenario's announce).
        announced = resolve("aps_plant.patient:load_patient_scenario")(scenario_file).announce
        params["controller"].setdefault("meals", "announced" if announced else "unannounced")
        self._sleep_cap(params, policy)
        plant, ctrl = params["plant"], params["controller"]
        if "estimator" in plant:
            ctrl.setdefault("estimator", plant.pop("estimator"))

    @classmethod
    def from_file(cls, path: str | Path) -> ClinicalProfile | None:
        """The profile of a design file; None for any other system file."""
        info = clinical_design_info(path)
        return None if info is None else cls(str(path), info)


#: The kinds of run, tried in order by :func:`run_profile` (the last one takes any file).
PROFILES: tuple[type[PaperProfile], ...] = (ClinicalProfile, PaperProfile)

RunProfile = PaperProfile  # the interface every profile has


def run_profile(path: str | Path) -> PaperProfile:
    """The profile of the run a system or design file defines. A design file with its
    patient entries malformed is a ConfigError (one line)."""
    for kind in PROFILES:
        found = kind.from_file(path)
        if found is not None:
            return found
    raise AssertionError("PaperProfile takes any system file")
