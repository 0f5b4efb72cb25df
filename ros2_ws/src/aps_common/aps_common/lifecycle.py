"""Managed (lifecycle) graph nodes: rclpy's lifecycle state machine on a :class:`GraphNode`.

A managed node (the pump, the controller) starts ``unconfigured``; a supervisor (the harness,
:mod:`aps_bringup.lifecycle`) drives ``configure -> activate`` through the standard
``/<node>/change_state`` service before the run, and ``deactivate -> cleanup`` after it.
Parameters are still validated at construction (a bad one stops the process with one line and
exit 2, before any service exists). Until it is ``active`` the node does not start the run
(the RunInfo waits), so the supervisor decides the order in which the loop comes up; while not
active it calls :meth:`on_inactive` (the pump refuses schedules and infuses basal only).
Every transition is logged (``lifecycle: <transition> -> <state>``).
"""

from __future__ import annotations

from typing import Any

from lifecycle_msgs.msg import State
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn

from .graph_node import GraphNode


class ManagedGraphNode(LifecycleNodeMixin, GraphNode):
    """A GraphNode with the ROS 2 lifecycle (``rclpy.lifecycle``)."""

    def __init__(self, name: str, upstream: tuple[str, ...] = (), **kwargs: Any) -> None:
        GraphNode.__init__(self, name, upstream, **kwargs)
        LifecycleNodeMixin.__init__(self)

    @property
    def active(self) -> bool:
        """True in the ``active`` state."""
        return self._state_machine.current_state[0] == State.PRIMARY_STATE_ACTIVE

    @property
    def lifecycle_state(self) -> str:
        """The current state's label (``unconfigured``, ``inactive``, ``active``, ...)."""
        return str(self._state_machine.current_state[1])

    def _transition(self, name: str, to: str) -> TransitionCallbackReturn:
        self.get_logger().info(f"lifecycle: {name} -> {to}")
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state: Any) -> TransitionCallbackReturn:
        return self._transition("configure", "inactive")

    def on_activate(self, state: Any) -> TransitionCallbackReturn:
        self.on_active()
        # A restarted node has its RunInfo and its matches before it is activated, and no
        # matched event need follow: check the start again once the state machine is in
        # ``active`` (after this callback returns), on a one-shot timer.
        self._after_activate = self.create_timer(
            0.0, self._start_when_active, clock=Clock(clock_type=ClockType.STEADY_TIME))
        return self._transition("activate", "active")

    def _start_when_active(self) -> None:
        self._after_activate.cancel()
        self.destroy_timer(self._after_activate)
        self._start_if_matched()

    def on_deactivate(self, state: Any) -> TransitionCallbackReturn:
        self.on_inactive()
        return self._transition("deactivate", "inactive")

    def on_cleanup(self, state: Any) -> TransitionCallbackReturn:
        self.on_inactive()
        return self._transition("cleanup", "unconfigured")

    def on_shutdown(self, state: Any) -> TransitionCallbackReturn:
        self.on_inactive()
        return self._transition("shutdown", "finalized")

    def _start_if_matched(self) -> None:
        if self.active:  # an inactive node does not start the run
            super()._start_if_matched()

    # ----- hooks ------------------------------------------------------------------------
    def on_active(self) -> None:
        """Entering ``active``."""

    def on_inactive(self) -> None:
        """Leaving ``active`` (or never there): the node must not act on the loop."""
