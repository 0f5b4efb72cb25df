"""Managed (lifecycle) graph nodes: rclpy's lifecycle state machine on a :class:`GraphNode`.

A managed node (the pump, the controller) starts ``unconfigured`` with its parameters declared
(a value of the wrong type stops the process with one line and exit 2, before any service
exists) and nothing else: no topic, no file read. A supervisor (the harness,
:mod:`aps_bringup.lifecycle`; by hand ``ros2 lifecycle set``) drives the standard
``/<node>/change_state`` service:

- ``configure``: the parameters are read and validated, the key files, the design and the
  node's state file loaded, its publishers and subscriptions (the sync topics and RunInfo
  included) created: the subclass's :meth:`ManagedGraphNode.configure`. A bad value (a
  :class:`ParamError`, e.g. an unreadable key file) fails the transition: the reason is logged
  (``lifecycle: configure failed: <reason>``, :attr:`ManagedGraphNode.configure_error`),
  whatever was created is destroyed again, and the node stays ``unconfigured``: fix the input
  and configure again.
- ``activate`` / ``deactivate``: gate the loop. Until it is ``active`` the node does not start
  the run (the RunInfo waits), so the supervisor decides the order in which the loop comes up;
  while not active it calls :meth:`ManagedGraphNode.on_inactive` (the pump refuses schedules
  and infuses basal only).
- ``cleanup``: everything ``configure`` made is released (:meth:`GraphNode.release_graph`,
  :meth:`ManagedGraphNode.release`); the node is ``unconfigured`` as at its start.

Every transition is logged (``lifecycle: <transition> -> <state>``).
"""

from __future__ import annotations

import traceback
from typing import Any

from lifecycle_msgs.msg import State
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn

from .graph_node import GraphNode
from .params import ParamError, declare

#: What a failed ``configure`` logs before its reason (read back by aps_bringup's supervisor).
CONFIGURE_FAILED = "lifecycle: configure failed: "


class ManagedGraphNode(LifecycleNodeMixin, GraphNode):
    """A GraphNode with the ROS 2 lifecycle (``rclpy.lifecycle``); ``parameters``: the
    subclass's parameters and their defaults (declared at construction, read at configure)."""

    def __init__(self, name: str, upstream: tuple[str, ...] = (),
                 parameters: dict[str, Any] | None = None, **kwargs: Any) -> None:
        GraphNode.__init__(self, name, upstream, managed=True, **kwargs)
        LifecycleNodeMixin.__init__(self)
        self._param_defaults = dict(parameters or {})
        declare(self, self._param_defaults)
        self.configured = False
        #: The reason the last ``configure`` failed (None: it did not).
        self.configure_error: str | None = None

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
        try:
            self.configure_graph()
            self.configure({n: self.get_parameter(n).value for n in self._param_defaults})
        except Exception as exc:  # noqa: BLE001 - rclpy would drop it without a word
            if isinstance(exc, ParamError):
                self.configure_error = str(exc)
            else:  # a bug: its traceback too
                self.configure_error = f"{type(exc).__name__}: {exc}"
                self.get_logger().error(traceback.format_exc())
            self.get_logger().error(CONFIGURE_FAILED + self.configure_error)
            self._release()
            return TransitionCallbackReturn.FAILURE
        self.configured, self.configure_error = True, None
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
        self._release()
        return self._transition("cleanup", "unconfigured")

    def on_shutdown(self, state: Any) -> TransitionCallbackReturn:
        self._release()
        return self._transition("shutdown", "finalized")

    def _release(self) -> None:
        """Back to the state of construction (a configure that failed half-way included)."""
        if self.configured:
            self.on_inactive()
        self.release()
        self.release_graph()
        self.configured = False

    def _start_if_matched(self) -> None:
        if self.active:  # an inactive node does not start the run
            super()._start_if_matched()

    # ----- hooks ------------------------------------------------------------------------
    def configure(self, params: dict[str, Any]) -> None:
        """``configure``: validate ``params`` (name -> value), load what they name and create
        the node's endpoints (:meth:`output`, :meth:`input`); a bad value raises
        :class:`ParamError`."""

    def release(self) -> None:
        """``cleanup`` (or a failed configure): release what :meth:`configure` acquired
        beyond endpoints and timers (worker processes, files); it may have got only part
        way."""

    def on_active(self) -> None:
        """Entering ``active``."""

    def on_inactive(self) -> None:
        """Leaving ``active`` (called only on a configured node): the node must not act on
        the loop."""
