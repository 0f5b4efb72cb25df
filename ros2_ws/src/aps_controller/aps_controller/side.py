"""What the controller node hands its decision side, and what it gets back (plain Python).

The controller node (:mod:`aps_controller.controller_node`) validates and authenticates
messages, keeps the lockstep and the clocks, signs and publishes; everything the run's kind
decides is its *side*, named by the run profile (:attr:`aps_common.profile.RunProfile.
controller`): :class:`aps_controller.paper_side.PaperSide` (the paper's robust controller on
its state estimate) or :class:`aps_controller.clinical_side.ClinicalSide` (the clinical loop,
or oref). A side takes samples, delivery reports, planned-input gaps and meal announcements,
and at a due transmission returns an :class:`Outcome`: the estimate to publish, the safety
events around it, and the schedule to send.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from aps_common.diagnostics import ERROR, OK, Status


@dataclass(frozen=True)
class Estimate:
    """The content of a ``/controller/estimate`` message (the step and stamp are the node's)."""

    state: list[float]
    estimator: str
    assumed_inputs: int
    samples_used: int
    inside_invariant: bool


@dataclass(frozen=True)
class Event:
    """A safety event to publish: its ``SafetyEvent`` kind by name, its reason text."""

    kind: str
    reason: str


@dataclass(frozen=True)
class Outcome:
    """One decision: the estimate, events before and after it, the schedule (``inputs``
    flattened step by step, ``input_dim`` per step, sent ``copies`` times) and the guard's
    tube for the transmission request (``(lower, upper)`` [mg/dL] per step of the sleep after
    this one, :mod:`aps_cgm.guard`; empty without a guard)."""

    estimate: Estimate
    inputs: list[float]
    input_dim: int
    next_step: int
    copies: int
    decision: Any  # what the diagnostics read: inside_invariant, next_transmission_step
    latency_ms: float
    before: tuple[Event, ...] = ()
    after: tuple[Event, ...] = ()
    tube: tuple[tuple[float, float], ...] = ()


class Side(Protocol):
    """The decision side of the controller node."""

    #: Inputs per step of a schedule and a delivery report.
    input_dim: int
    #: Delivery reports from before a (re)start are wanted (the estimate resumes).
    delivery_history: bool

    @property
    def policy_name(self) -> str:
        """The policy schedules carry."""

    def start(self) -> None:
        """Build what needs the node's own parameters validated first (the estimator)."""

    def describe(self) -> str:
        """The start-up log line."""

    def add_samples(self, samples: Sequence[tuple[int, float]]) -> str | None:
        """An authentic transmission's samples; a refusal reason if they conflict."""

    def add_delivery(self, step: int, inputs: Sequence[float]) -> None:
        """The pump's report of what it delivered at ``step``."""

    def not_delivered(self, step: int) -> None:
        """The pump finished ``step`` without a report: nothing but basal was delivered."""

    def has_delivery(self, step: int) -> bool:
        """A report of ``step`` was taken (after a restart, the only sign of it)."""

    def announce(self, step: int, carbs_g: float) -> None:
        """An authentic meal announcement; ValueError if its content is malformed."""

    def decide(self, step: int) -> Outcome:
        """The decision on the transmission of ``step``."""

    def snapshot(self) -> dict:
        """State to persist across a restart."""


def controller_status(policy: str, last: Any, latency_ms: list[float]) -> list[Status]:
    """The controller's diagnostics: policy, the last decision's inside-C∞ flag (ERROR when
    the estimate is outside: the guarantee does not hold there) and the decision latency
    [ms] of the decisions since the previous report."""
    inside = last is None or bool(last.inside_invariant)
    values: dict = {"policy": policy, "inside_invariant": inside,
                    "decisions": len(latency_ms)}
    if latency_ms:
        values.update(latency_ms_last=latency_ms[-1], latency_ms_max=max(latency_ms))
    if last is not None:
        values["next_transmission_step"] = last.next_transmission_step
    return [Status("controller: decision", OK if inside else ERROR,
                   "state inside C∞" if inside else "estimated state outside C∞", values)]
