"""The supervisor of the managed nodes: lifecycle transitions in a defined order.

Bring-up (before the start signal): configure the pump and the controller (both at once: each
reads its parameters, keys and design and creates its endpoints, and neither acts before it is
active), then, once the graph is connected, activate the pump, then the controller, so that no
schedule can reach a pump that would refuse it. A refused ``configure`` is an error naming the
node and its reason (``explain``: the reason the node logged).
Shut-down (after the last step): deactivate the controller, then the pump; clean both up,
one after the other, each counted done only once the node answers ``get_state`` again: a node
process destroys the endpoints it released after its cleanup reply, outside the service
callback (aps_common.node_main.renew_executor), and answers nothing while it does, so a graph
stopped on the reply alone could signal a node still inside the destruction (seen: seconds on
a loaded machine, then its stop deadline cut it, exit 130).
A node restarted mid-run (fault injection) comes back ``unconfigured`` and is configured and
activated again, without blocking the run (:meth:`Supervisor.poll`). Every transition is
recorded (``log``: node, transition, success, wall time since the supervisor started).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState

#: The managed nodes, in bring-up order.
MANAGED = ("pump", "controller")
CONFIGURE = [(n, "configure") for n in MANAGED]
ACTIVATE = [(n, "activate") for n in MANAGED]
UP = CONFIGURE + ACTIVATE
DOWN = [(n, "deactivate") for n in reversed(MANAGED)] + [(n, "cleanup") for n in reversed(MANAGED)]
TRANSITIONS = {"configure": Transition.TRANSITION_CONFIGURE,
               "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE,
               "cleanup": Transition.TRANSITION_CLEANUP}


#: Transitions after which a node process destroys endpoints before it answers again.
RELEASING = ("cleanup",)
#: The state each transition leads to (lifecycle_msgs labels).
AFTER = {"configure": "inactive", "activate": "active", "deactivate": "inactive",
         "cleanup": "unconfigured"}
RETRY_S = 1.0
#: How often a node that has just cleaned up is asked again whether it answers [s].
SETTLE_RETRY_S = 0.25


def change_request(transition: str) -> ChangeState.Request:
    """The ``change_state`` request of ``transition`` (a key of :data:`TRANSITIONS`)."""
    req = ChangeState.Request()
    req.transition.id = TRANSITIONS[transition]
    return req


def carried_out(transition: str, label: str) -> bool:
    """Whether a node in state ``label`` has carried out ``transition`` (how an unanswered
    request is checked against ``get_state``)."""
    return label == AFTER[transition]


class LifecycleError(RuntimeError):
    """A transition was refused or did not complete in time."""


class Supervisor:
    """Drives ``/<node>/change_state`` from the harness's monitor node."""

    def __init__(self, node: Any, names: list[str],
                 explain: Callable[[str], str] | None = None) -> None:
        self.node = node
        self.explain = explain
        self.names = [n for n in MANAGED if n in names]
        self.clients = {n: node.create_client(ChangeState, f"/{n}/change_state")
                        for n in self.names}
        self.state_clients = {n: node.create_client(GetState, f"/{n}/get_state")
                              for n in self.names}
        self.log: list[dict] = []
        self._t0 = time.monotonic()
        self._queue: list[tuple[str, str]] = []
        self._pending: tuple | None = None

    def _request(self, name: str, transition: str) -> Any:
        return self.clients[name].call_async(change_request(transition))

    def _record(self, name: str, transition: str, ok: bool) -> None:
        self.log.append({"node": name, "transition": transition, "success": ok,
                         "t_s": round(time.monotonic() - self._t0, 3)})
        if ok:
            return
        if transition == "configure":
            reason = self.explain(name) if self.explain is not None else ""
            raise LifecycleError(f"node '{name}' refused to start: " + (
                reason or "lifecycle transition 'configure' failed (its log says why)"))
        raise LifecycleError(f"{name}: lifecycle transition '{transition}' refused")

    def run(self, steps: list[tuple[str, str]], spin: Callable[[], None],
            timeout_s: float = 30.0, together: bool = False) -> None:
        """Carry out ``steps`` (``UP``, ``CONFIGURE``, ``ACTIVATE`` or ``DOWN``) one after the
        other, spinning the node; ``together``: all requests at once, once every node's service
        is there (their results are recorded in the order of ``steps``).

        A service that is ready has matched this client's requests, not necessarily its
        replies: a node that answers at once (configure right after its start) may answer
        into the void. So, as in :meth:`poll`, a request without a reply for
        :data:`RETRY_S` is checked against the node's state (``get_state``) and counts as
        carried out if the node is in the transition's target state, else is sent again."""
        steps = [(n, t) for n, t in steps if n in self.clients]
        for batch in ([steps] if together else [[s] for s in steps]):
            deadline = time.monotonic() + timeout_s
            for name, _ in batch:
                while not self.clients[name].service_is_ready():
                    if time.monotonic() > deadline:
                        raise LifecycleError(f"{name}: no lifecycle service after "
                                             f"{timeout_s:g} s")
                    spin()
            # The transitions get their own timeout_s from here: the wait for the services
            # is a node's start-up (its imports: tens of seconds on a loaded machine), and a
            # configure sent late in that wait had only what was left of it.
            now = time.monotonic()
            deadline = now + timeout_s
            # name, transition -> [request future, sent at, get_state probe, outcome]
            pending = {(n, t): [self._request(n, t), now, None, None] for n, t in batch}
            while any(p[3] is None for p in pending.values()):
                now = time.monotonic()
                if now > deadline:
                    late = [f"'{t}' of {n}" for (n, t), p in pending.items() if p[3] is None]
                    raise LifecycleError(f"{', '.join(late)} did not complete in "
                                         f"{timeout_s:g} s")
                for (name, transition), p in pending.items():
                    if p[3] is None:
                        self._advance(name, transition, p, now)
                spin()
            for (name, transition), p in pending.items():
                self._record(name, transition, p[3])
            self._settle([n for (n, t), p in pending.items() if t in RELEASING and p[3]],
                         spin, deadline, timeout_s)

    def _settle(self, names: list[str], spin: Callable[[], None], deadline: float,
                timeout_s: float) -> None:
        """Wait until each of ``names`` answers ``get_state`` (asked again every
        :data:`SETTLE_RETRY_S`, a reply may be lost; an answer to any of the calls counts):
        it is back in its spin loop, so what its last transition released is destroyed (see
        the module docstring)."""
        probes = {n: ([self.state_clients[n].call_async(GetState.Request())], time.monotonic())
                  for n in names}
        while probes:
            now = time.monotonic()
            if now > deadline:
                raise LifecycleError(f"{', '.join(probes)}: no answer to get_state "
                                     f"{timeout_s:g} s after its cleanup (still destroying "
                                     "its endpoints?)")
            for n, (futs, sent) in list(probes.items()):
                if any(f.done() for f in futs):
                    del probes[n]
                elif now - sent > SETTLE_RETRY_S:
                    futs.append(self.state_clients[n].call_async(GetState.Request()))
                    probes[n] = (futs, now)
            if probes:
                spin()

    def _advance(self, name: str, transition: str, p: list, now: float) -> None:
        """One request of :meth:`run` (``p``: future, sent at, probe, outcome)."""
        fut, sent, probe, _ = p
        if fut.done():
            p[3] = bool(fut.result().success)
        elif probe is not None and probe.done():
            if carried_out(transition, probe.result().current_state.label):
                p[3] = True  # carried out; the reply was lost
            else:  # not received (or its refusal's reply lost): send again
                p[:3] = [self._request(name, transition), now, None]
        elif probe is None and now - sent > RETRY_S:
            p[2] = self.state_clients[name].call_async(GetState.Request())
        elif probe is not None and now - sent > 2 * RETRY_S:  # the probe's reply lost too
            p[1:3] = [now, None]

    def restarted(self, name: str) -> None:
        """``name`` came back unconfigured: configure and activate it (see :meth:`poll`)."""
        if name in self.clients:
            self._queue += [(name, "configure"), (name, "activate")]

    @property
    def idle(self) -> bool:
        """No transition queued or waiting for its reply."""
        return self._pending is None and not self._queue

    def poll(self) -> None:
        """Advance queued transitions without blocking (called from the harness loop).

        A restarted node's services appear while discovery may still hold the dead
        process's, and a request sent before the new server is matched is lost: so each
        request is checked against the node's own state (``get_state``, answered only by a
        live process; asked again every :data:`RETRY_S` until it answers) when no reply has
        come within :data:`RETRY_S`, and sent again if the state shows it was not carried
        out.
        """
        now = time.monotonic()
        if self._pending is None:
            if not self._queue:
                return
            name, transition = self._queue[0]
            self._pending = (name, transition, self._request(name, transition), now, None)
            return
        name, transition, fut, sent, probe = self._pending
        if fut is not None and fut.done():
            self._queue.pop(0)
            self._pending = None
            self._record(name, transition, bool(fut.result().success))
            return
        if probe is not None and probe.done():
            label = probe.result().current_state.label
            if carried_out(transition, label):  # the reply was lost
                self._queue.pop(0)
                self._pending = None
                self._record(name, transition, True)
            else:  # not received: send again
                self._pending = (name, transition, self._request(name, transition), now, None)
            return
        if now - sent > RETRY_S:  # no reply (nor to the last probe) for a while: ask again
            self._pending = (name, transition, fut, now,
                             self.state_clients[name].call_async(GetState.Request()))
