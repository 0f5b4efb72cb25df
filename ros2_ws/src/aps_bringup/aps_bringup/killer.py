"""Node kills of a fault plan, driven from the harness loop (the malformed and rogue
messages are the injector processes', :mod:`aps_bringup.injector`)."""

from __future__ import annotations

import json
from pathlib import Path

from aps_common.faults import FaultPlan
from aps_common.topology import RECORDER

from .lifecycle import Supervisor
from .monitor import Monitor
from .processes import Graph


class Killer:
    """Kills and restarts nodes as the fault plan says, standing in for a dead node.

    While a lockstep node is down, its downstream would wait for it forever; the stand-in
    announces the dead node's steps with its last counts (it publishes nothing), exactly as if
    the node had been there and silent. On restart the node resumes at the next step with its
    counts and its own saved state (sequence numbers); its buffers are gone.
    """

    def __init__(self, plan: FaultPlan, graph: Graph, monitor: Monitor, out: Path,
                 supervisor: Supervisor | None = None) -> None:
        self.plan, self.graph, self.monitor, self.out = plan, graph, monitor, out
        self.supervisor = supervisor
        self.pending = sorted(plan.kills, key=lambda k: k["at_step"])
        self.dead: dict[str, dict] = {}  # node -> {"until": plant step, "last": StepSync}
        self.restarts: dict[str, int] = {}
        self.recorder_down_steps = 0
        #: Whom a dead node's stand-in waits for (the run profile's lockstep needs).
        self.needs = monitor.profile.lockstep_needs()

    def step(self) -> None:
        """Act on the monitor's view of the run (called from the harness loop)."""
        m = self.monitor
        for k in list(self.pending):
            name, at = k["node"], k["at_step"]
            if name == RECORDER:  # not in the barrier: killed from outside when due
                if m.plant_step >= at:
                    self.graph.kill(name)
                else:
                    continue
            elif self.graph.procs[name].poll() is None or m.step_of(name) < at:
                # Lockstep nodes kill themselves (SIGKILL) right after finishing `at`, so the
                # kill lands at an exact step; wait for the death and its last StepSync.
                continue
            self.graph.down.add(name)
            self.pending.remove(k)
            self.dead[name] = {"until": at + k.get("restart_after", 0),
                               "last": m.syncs.get(name), "since": m.plant_step}
        for name, d in list(self.dead.items()):
            if name in self.needs and d["last"] is not None:
                self._stand_in(name, d)
            if m.plant_step >= d["until"]:
                self._restart(name, d)

    def _stand_in(self, name: str, d: dict) -> None:
        last = d["last"]
        while True:
            t = self.monitor.step_of(name) + 1
            if t > self.monitor.cfg.steps or not all(
                    self.monitor.step_of(u) >= t + off for u, off in self.needs[name]):
                return
            self.monitor.announce_for(name, t, list(last.topics), list(last.published_counts))

    def _restart(self, name: str, d: dict) -> None:
        del self.dead[name]
        if name == RECORDER:
            self.recorder_down_steps += self.monitor.plant_step - d["since"]
        else:
            f = self.out / f"state_{name}.json"
            state = json.loads(f.read_text()) if f.is_file() else {}
            last = d["last"]
            step = self.monitor.step_of(name)
            state.update(resume_step=step + 1,
                         counts=dict(zip(last.topics, last.published_counts)) if last else {},
                         ready_matches=self.monitor.expected_without(name, self.graph.down))
            f.write_text(json.dumps(state))
        self.graph.start(name)
        if self.supervisor is not None:  # a managed node restarts unconfigured
            self.supervisor.restarted(name)
        self.restarts[name] = self.restarts.get(name, 0) + 1
