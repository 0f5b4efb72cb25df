"""Offline set computations for the self-triggered artificial pancreas (no ROS imports).

Modules, one concept each: :mod:`~aps_offline.polytope` (H-polytopes),
:mod:`~aps_offline.system` (system files), :mod:`~aps_offline.invariant` (maximal RCI set and
its certificate), :mod:`~aps_offline.safe_time` (α, X_j, τ(x)), :mod:`~aps_offline.schedule`
(transmission schedules and energy), :mod:`~aps_offline.figures`, :mod:`~aps_offline.cli`.
"""

__version__ = "0.1.0"
