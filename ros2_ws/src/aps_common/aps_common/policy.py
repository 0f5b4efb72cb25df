"""Names of the transmission policies, and what a clinical policy's name means.

The paper's controller (:mod:`aps_controller.decision`) takes :data:`PAPER_POLICIES`; a
patient's design file (:mod:`aps_common.profile`) takes :data:`CLINICAL_RUN_POLICIES`: the
clinical controller's and OpenAPS's (:data:`OREF_POLICIES`, :mod:`aps_controller.oref_policy`).

The policy says when the CGM transmits next; everything else (the plan, the low-glucose
suspend, meal wakes) is the same controller for every policy:

* ``periodic``: every step (the CGM's 5 min).
* ``self-triggered``: after α steps, the design's safe time (the paper's policy); every step
  while the robust state is outside C∞.
* ``adaptive``: after τ(z) = max{j : z in X_j} steps (capped).
* ``self-triggered+guard``, ``adaptive+guard``: as without ``+guard``, with the CGM-side
  guard (:mod:`aps_cgm.guard`): each sleep request carries the tube of CGM values consistent
  with the guarantee, the CGM transmits at once when a sample leaves it, and outside C∞ the
  sleep is the reachable set's answer (the steps for which z_1..z_j in C∞ whatever w in W)
  instead of one step.
* ``fixed-K`` (K = 2 .. FIXED_K_MAX): a timer, every K steps whatever the state (the honest
  baseline: the same controller without the analysis). ``fixed-1`` is ``periodic``.

One module so that the study, the graph's nodes and the bring-up parse a name the same way.
"""

from __future__ import annotations

import re

#: Policies of the clinical controller besides fixed-K.
CLINICAL_BASE = ("periodic", "self-triggered", "adaptive", "self-triggered+guard",
                 "adaptive+guard")
GUARD_SUFFIX = "+guard"
#: The longest timer: 12 steps = 1 h (the CGM's clinical sleep limit).
FIXED_K_MAX = 12
#: The clinical controller's default cap on adaptive's τ(z) [steps]
#: (:class:`aps_controller.clinical_decision.ClinicalSettings`).
CLINICAL_ADAPTIVE_MAX = 12
#: The fixed-K names in order, K = 2 .. FIXED_K_MAX.
FIXED_POLICIES = tuple(f"fixed-{k}" for k in range(2, FIXED_K_MAX + 1))
CLINICAL_POLICIES = CLINICAL_BASE + FIXED_POLICIES
#: Policies of the paper's controller (:class:`aps_controller.decision.Controller`).
PAPER_POLICIES = ("periodic", "self-triggered", "schedule", "adaptive", "loss-tolerant")
#: OpenAPS's oref0 / oref1, which decide instead of the clinical controller (a design file).
OREF_POLICIES = ("oref0", "oref1")
#: What a run on a patient's design file takes.
CLINICAL_RUN_POLICIES = CLINICAL_POLICIES + OREF_POLICIES

_FIXED = re.compile(r"fixed-(\d+)")


def fixed_k(policy: str) -> int | None:
    """K of a ``fixed-K`` policy (``fixed-1`` and ``periodic``: 1), else None. Raises
    ValueError for a fixed-K name with K outside 1..FIXED_K_MAX."""
    if policy == "periodic":
        return 1
    m = _FIXED.fullmatch(policy)
    if m is None:
        return None
    k = int(m.group(1))
    if not 1 <= k <= FIXED_K_MAX:
        raise ValueError(f"policy {policy!r}: K must be in 1..{FIXED_K_MAX}")
    return k


def canonical(policy: str) -> str:
    """The policy's canonical name (``fixed-1`` is ``periodic``); ValueError for an unknown
    clinical policy."""
    k = fixed_k(policy)
    if k == 1:
        return "periodic"
    if k is None and policy not in CLINICAL_BASE:
        raise ValueError(f"unknown clinical policy {policy!r}; expected one of "
                         f"{', '.join(CLINICAL_BASE)} or fixed-K (K = 1..{FIXED_K_MAX})")
    return policy


def guarded(policy: str) -> bool:
    """Does ``policy`` use the CGM-side guard?"""
    return policy.endswith(GUARD_SUFFIX)


def base(policy: str) -> str:
    """The policy without its guard (``self-triggered+guard`` -> ``self-triggered``)."""
    return policy[:-len(GUARD_SUFFIX)] if guarded(policy) else policy


def is_clinical(policy: str) -> bool:
    """Is ``policy`` a policy of the clinical controller?"""
    try:
        canonical(policy)
    except ValueError:
        return False
    return True
