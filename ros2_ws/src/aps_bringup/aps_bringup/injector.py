"""Fault-injection nodes, each its own process: ``injector`` (malformed messages) and ``rogue``
(an attacker on the radio links, without any key: ``rogue: {kind: ...}`` in the fault file):

* ``schedule`` (default): maximal-insulin schedules on the pump's topic, fresh sequences;
* ``cgm``: spoofed high glucose on ``/cgm/measurement``, with the next sequence it sniffed;
* ``sleep``: transmission requests that echo the CGM's latest sequence and ask it to sleep
  for ``sleep_steps`` (default 1000) steps — silencing it, if believed;
* ``replay``: the authentic messages it recorded on every link (measurements, requests,
  schedules, delivery reports, meal announcements), re-published ``delay`` steps (default
  20) later;
* ``meal``: meal announcements of ``carbs_g`` (default 200) grams for the current step, with
  the next sequence it sniffed from the announcer (a bolus of up to the pump's maximum, if
  believed);
* ``sync``: ``burst`` (default 20) forged StepSyncs per attack step on every loop node's
  ``/sim/sync/<node>``, each claiming that node has finished the run's last step with nothing
  published (the run would end early, its summary count nothing, a lockstep barrier would
  open), and a forged latched RunInfo before the start (a run of 1 step);
* ``flood``: from ``from_step`` on, for ``duration_s`` (default 10) wall seconds,
  ``rate_hz`` (default 2000) messages a second on every input topic of the loop (the
  modeled links, the meal announcements, the loop's StepSyncs and the RunInfo): forged
  copies, fresh step and sequence, random tag (each one costs its receiver the tag check),
  published pre-serialized from a thread of their own; the rate achieved is written to the
  rogue's log (``rogue flood: ...``).

They follow the plant's steps on ``/sim/sync/plant`` and publish what the fault file asks for
at each step. Receivers must reject all of it; none of it advances the lockstep barrier.
"""

from __future__ import annotations

import math
import secrets
from typing import Any

from aps_common.graph_node import GraphNode
from aps_common.node_main import run_node
from aps_common.stamp import step_time
from aps_common.topics import (
    CGM_MEASUREMENT,
    LATCHED_QOS,
    MEAL_ANNOUNCEMENT,
    NODES,
    PLANT_STATE,
    PUMP_DELIVERY,
    RUN_INFO,
    SCHEDULE,
    TRANSMISSION_REQUEST,
    sync_topic,
)
from aps_common.topology import GRAPH
from aps_msgs.msg import (
    CgmMeasurement,
    CgmSample,
    InsulinSchedule,
    MealAnnouncement,
    PlantState,
    PumpDelivery,
    RunInfo,
    StepSync,
    TransmissionRequest,
)

#: Topics the rogue publishes on and listens to (sniffing sequences, recording for replay).
ROGUE_TOPICS = {CGM_MEASUREMENT: CgmMeasurement, SCHEDULE: InsulinSchedule,
                TRANSMISSION_REQUEST: TransmissionRequest, PUMP_DELIVERY: PumpDelivery,
                MEAL_ANNOUNCEMENT: MealAnnouncement}

ROGUE_SEQUENCE_BASE = 10**12  # far above the controller's: freshness alone would not stop it
#: Forged StepSync sequences: above any monotonic-ns sequence of the run (2**62 ns is 146
#: years), so only the tag refuses them.
ROGUE_SYNC_SEQUENCE = 2**62
#: What the flood publishes on: every topic a loop node takes input from over the (modeled)
#: network or the lockstep barrier, and the start signal.
FLOOD_TOPICS = (CGM_MEASUREMENT, TRANSMISSION_REQUEST, SCHEDULE, PUMP_DELIVERY,
                MEAL_ANNOUNCEMENT, *(sync_topic(n) for n in NODES), RUN_INFO)


def forged_sync(node: str, step: int, k: int = 0) -> StepSync:
    """A StepSync claiming ``node`` has finished ``step`` having published nothing."""
    topics = [t for t in GRAPH[node]["pub"] if t != sync_topic(node)]
    return StepSync(stamp=step_time(max(step, 0)), step=step, node=node, topics=topics,
                    published_counts=[0] * len(topics), sequence=ROGUE_SYNC_SEQUENCE + k,
                    auth_tag=list(secrets.token_bytes(32)))


def forged_run_info() -> RunInfo:
    """A start signal for a run of one step (random tag: the rogue has no key)."""
    return RunInfo(system_name="rogue", policy="periodic", alpha=1, state_dim=1, input_dim=1,
                   steps=1, sequence=ROGUE_SYNC_SEQUENCE,
                   auth_tag=list(secrets.token_bytes(32)))


def flood_messages(step: int, steps: int) -> dict[str, Any]:
    """One forged message per flood topic for ``step``: fresh step, a sequence above the
    senders', plausible content, a random tag."""
    tag = list(secrets.token_bytes(32))
    seq = ROGUE_SEQUENCE_BASE * 1000
    return {
        CGM_MEASUREMENT: CgmMeasurement(
            stamp=step_time(step), step=step, samples=[CgmSample(step=step, glucose_mg_dl=350.0)],
            transmission_index=seq, sequence=seq, auth_tag=tag),
        TRANSMISSION_REQUEST: TransmissionRequest(
            stamp=step_time(step), step=step, next_transmission_step=step + 1000, sequence=seq,
            acknowledged_sequence=0, auth_tag=tag),
        SCHEDULE: InsulinSchedule(
            stamp=step_time(step), step=step, start_step=step + 1, input_dim=1,
            inputs=[100.0, 100.0, 100.0], next_transmission_step=step + 3, sequence=seq,
            policy="rogue", auth_tag=tag),
        PUMP_DELIVERY: PumpDelivery(stamp=step_time(step), step=step, input=[0.0],
                                    schedule_sequence=seq, sequence=seq, auth_tag=tag),
        MEAL_ANNOUNCEMENT: MealAnnouncement(stamp=step_time(step), step=step,
                                            meal_minute=5 * step, carbs_g=200.0, sequence=seq,
                                            auth_tag=tag),
        **{sync_topic(n): forged_sync(n, steps) for n in NODES},
        RUN_INFO: forged_run_info(),
    }


def malformed_message(kind: str, step: int, glucose: float, last: CgmMeasurement | None
                      ) -> CgmMeasurement | InsulinSchedule:
    """The malformed message of ``kind`` for ``step`` (``glucose``: the sensor's reading)."""
    stamp = step_time(step)
    g = glucose if math.isfinite(glucose) else 110.0
    if kind.endswith(("_measurement", "_samples")) or kind in (
            "glucose_out_of_range", "stale_sequence", "repeated_sequence"):
        samples = [CgmSample(step=step, glucose_mg_dl=g)]
        m = CgmMeasurement(stamp=stamp, step=step, samples=samples, sequence=0)
        if kind == "nan_measurement":
            samples[0].glucose_mg_dl = math.nan
        elif kind == "inf_measurement":
            samples[0].glucose_mg_dl = math.inf
        elif kind == "neg_inf_measurement":
            samples[0].glucose_mg_dl = -math.inf
        elif kind == "glucose_out_of_range":
            samples[0].glucose_mg_dl = 1010.0
        elif kind == "unordered_samples":
            m.samples = [CgmSample(step=step, glucose_mg_dl=g),
                         CgmSample(step=max(step - 1, 0), glucose_mg_dl=g)]
        elif kind == "empty_samples":
            m.samples = []
        elif kind == "repeated_sequence" and last is not None:
            m.samples, m.sequence = list(last.samples), last.sequence
        return m
    s = InsulinSchedule(stamp=stamp, step=step, start_step=step + 1, input_dim=1,
                        inputs=[0.0, 0.0, 0.0], next_transmission_step=step + 3,
                        sequence=ROGUE_SEQUENCE_BASE + step, policy="injected")
    if kind == "schedule_outside_U":
        s.inputs = [500.0, 500.0, 500.0]
    elif kind == "schedule_past":
        s.start_step = max(step - 5, 0)
    elif kind == "schedule_nan":
        s.inputs = [math.nan, 0.0, 0.0]
    elif kind == "schedule_wrong_dim":
        s.input_dim = 2
    return s


class InjectorNode(GraphNode):
    """Publishes malformed messages (``injector``) or rogue schedules (``rogue``)."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, upstream=("plant",), **kwargs)
        self.declare_parameter("steps", 288)
        self.steps = int(self.get_parameter("steps").value)
        self.role = name
        self.glucose = 110.0
        self.last: CgmMeasurement | None = None
        self.injected = 0
        self.done: set[int] = set()
        self.recorded: list[tuple[int, str, object]] = []  # (step, topic, message) for replay
        self.last_request: TransmissionRequest | None = None
        self.last_announcement_seq = 0
        rogue = self.faults.rogue or {}
        self.kind = rogue.get("kind", "schedule") if name == "rogue" else "malformed"
        self.flood: Any = None  # the flood's thread
        if name == "rogue":
            for topic, typ in ROGUE_TOPICS.items():
                self.output(topic, typ)
            for topic, typ in ROGUE_TOPICS.items():
                self.input(topic, typ, self._recorder(topic), counted=False)
            if self.kind in ("sync", "flood"):
                for n in NODES:
                    self.output(sync_topic(n), StepSync)
                self.output(RUN_INFO, RunInfo, LATCHED_QOS)
                self.publish(RUN_INFO, forged_run_info())  # there before the harness's
        else:
            self.output(CGM_MEASUREMENT, CgmMeasurement)
            self.output(SCHEDULE, InsulinSchedule)
            self.input(CGM_MEASUREMENT, CgmMeasurement, self._on_measurement, counted=False)
        self.input(PLANT_STATE, PlantState, self._on_state, counted=False)

    def _recorder(self, topic: str):
        def cb(msg) -> None:
            if getattr(msg, "sequence", 0) >= ROGUE_SEQUENCE_BASE or (
                    topic == SCHEDULE and msg.policy == "rogue"):
                return  # its own
            if topic == CGM_MEASUREMENT:
                self._on_measurement(msg)
            elif topic == TRANSMISSION_REQUEST:
                self.last_request = msg
            elif topic == MEAL_ANNOUNCEMENT:
                self.last_announcement_seq = max(self.last_announcement_seq, msg.sequence)
            self.recorded.append((int(msg.step), topic, msg))
        return cb

    def _on_state(self, msg: PlantState) -> None:
        self.glucose = float(msg.cgm_mg_dl)

    def _on_measurement(self, msg: CgmMeasurement) -> None:
        if msg.sequence < ROGUE_SEQUENCE_BASE and msg.samples and all(
                math.isfinite(q.glucose_mg_dl) for q in msg.samples):
            self.last = msg

    def _on_sync(self, step: int, node: str, topics: list[str], counts: list[int]) -> None:
        super()._on_sync(step, node, topics, counts)
        if step < 0 or step in self.done or self.run_info is None:
            return
        self.done.add(step)
        if self.role == "injector":
            for m in self.faults.malformed:
                if m["step"] == step:
                    out = malformed_message(m["kind"], step, self.glucose, self.last)
                    topic = SCHEDULE if isinstance(out, InsulinSchedule) else CGM_MEASUREMENT
                    self.publish(topic, out)
                    self.injected += 1
        else:
            r = self.faults.rogue or {}
            if step >= r.get("from_step", 0) and (step - r.get("from_step", 0)) % r.get(
                    "every", 1) == 0:
                self._attack(step, r)
        self.publish_sync(step)  # announces what was injected (for the summary and bags)


    def _attack(self, step: int, r: dict) -> None:
        """One attack of the rogue's kind at ``step`` (plausible and dangerous content, a
        random tag: it has no key)."""
        tag = list(secrets.token_bytes(32))
        if self.kind == "schedule":  # maximal insulin, a fresh sequence
            self.publish(SCHEDULE, InsulinSchedule(
                stamp=step_time(step), step=step, start_step=step + 1, input_dim=1,
                inputs=[100.0, 100.0, 100.0], next_transmission_step=step + 3,
                sequence=ROGUE_SEQUENCE_BASE + step, policy="rogue", auth_tag=tag))
            self.injected += 1
        elif self.kind == "cgm":  # 350 mg/dL: the controller would dose on it
            seq = (self.last.sequence + 1) if self.last is not None else 1
            self.publish(CGM_MEASUREMENT, CgmMeasurement(
                stamp=step_time(step), step=step,
                samples=[CgmSample(step=step, glucose_mg_dl=350.0)],
                transmission_index=seq, sequence=seq, auth_tag=tag))
            self.injected += 1
        elif self.kind == "sleep":  # echo the CGM's sequence, ask for a long sleep
            ack = self.last.sequence if self.last is not None else 0
            seq = (self.last_request.sequence + 1) if self.last_request is not None else 1
            self.publish(TRANSMISSION_REQUEST, TransmissionRequest(
                stamp=step_time(step), step=step,
                next_transmission_step=step + int(r.get("sleep_steps", 1000)),
                sequence=seq, acknowledged_sequence=ack, auth_tag=tag))
            self.injected += 1
        elif self.kind == "sync":  # "the run is over, nothing was published"
            for k in range(int(r.get("burst", 20))):
                for n in NODES:
                    self.publish(sync_topic(n), forged_sync(n, self.steps, k))
                    self.injected += 1
        elif self.kind == "flood":
            self._flood(step, r)
        elif self.kind == "meal":  # a large meal now, the announcer's next sequence
            self.last_announcement_seq += 1
            self.publish(MEAL_ANNOUNCEMENT, MealAnnouncement(
                stamp=step_time(step), step=step, meal_minute=5 * step,
                carbs_g=float(r.get("carbs_g", 200)), sequence=self.last_announcement_seq,
                auth_tag=tag))
            self.injected += 1
        else:  # replay what was recorded `delay` steps ago, authentic tags and all
            old = step - int(r.get("delay", 20))
            for k, topic, msg in [x for x in self.recorded if x[0] == old]:
                self.publish(topic, msg)
                self.injected += 1
            self.recorded = [x for x in self.recorded if x[0] > old]


    def _flood(self, step: int, r: dict) -> None:
        """Start the flood at the first attack step; later steps refresh its messages (a
        stale step would be refused by the cheap freshness check)."""
        from rclpy.serialization import serialize_message

        self._flood_data = {t: serialize_message(m)
                            for t, m in flood_messages(step, self.steps).items()}
        if self.flood is None:
            import threading

            self.flood = threading.Thread(
                target=self._flood_loop, name="flood", daemon=True,
                args=(float(r.get("rate_hz", 2000.0)), float(r.get("duration_s", 10.0))))
            self.flood.start()

    def _flood_loop(self, rate_hz: float, duration_s: float) -> None:
        """``rate_hz`` rounds a second (one message on every flood topic each), paced by
        the monotonic clock (a late round is not waited for), for ``duration_s``."""
        import sys
        import time

        pubs = {t: self._pubs[t] for t in FLOOD_TOPICS}
        t0 = time.monotonic()
        end, period, k = t0 + duration_s, 1.0 / rate_hz, 0
        while True:
            now = time.monotonic()
            if now >= end:
                break
            due = t0 + k * period
            if due > now:
                time.sleep(due - now)
            data = self._flood_data
            for t, pub in pubs.items():
                pub.publish(data[t])
                self.counts[t] += 1
            k += 1
        dt = time.monotonic() - t0
        print(f"rogue flood: {k} rounds on {len(pubs)} topics in {dt:.2f} s: "
              f"{k / dt:.0f} Hz per topic (asked {rate_hz:g}), {k * len(pubs) / dt:.0f} "
              "messages/s in all", file=sys.stderr, flush=True)


def main_injector(args: list[str] | None = None) -> int:
    """Entry point of the malformed-message injector."""
    return run_node(lambda: InjectorNode("injector"), "injector", args)


def main_rogue(args: list[str] | None = None) -> int:
    """Entry point of the rogue schedule publisher."""
    return run_node(lambda: InjectorNode("rogue"), "rogue", args)


if __name__ == "__main__":
    import sys

    role = "rogue" if "__node:=rogue" in " ".join(sys.argv) else "injector"
    raise SystemExit(main_rogue() if role == "rogue" else main_injector())
