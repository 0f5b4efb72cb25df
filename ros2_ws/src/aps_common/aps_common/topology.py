"""The node graph of a run, written once: which nodes exist, where their code is, what each
publishes and subscribes, and whom each waits for in lockstep.

The harness starts processes from :data:`NODE_CLASSES` (the module part), the component
container builds nodes from it (the class part), the monitor derives the endpoint counts a
connected graph must reach from :data:`GRAPH` (:func:`graph_for`), and a dead node's
stand-in follows :data:`PROXY_NEEDS`. Topic names are :mod:`aps_common.topics`'.
"""

from __future__ import annotations

from .topics import (
    CGM_MEASUREMENT,
    CLOCK,
    ESTIMATE,
    GRAPH_TOPICS,
    MEAL_ANNOUNCEMENT,
    PLANT_STATE,
    PUMP_DELIVERY,
    SAFETY_EVENTS,
    SCHEDULE,
    TRANSMISSION_REQUEST,
    sync_topic,
)

#: The bag recorder (aps_bag) of runs with ``record``: subscribes to every graph topic and
#: publishes nothing but its readiness heartbeat.
RECORDER = "recorder"
BRIDGE = "bridge"  # the Foxglove bridge (aps_viz), started by ``aps-run --viz``
#: Fault-injection processes (aps_bringup.injector), started when the fault plan asks.
INJECTOR_ROLES = ("injector", "rogue")

#: ``module:Class`` of every node a run can start (the injector roles take their name).
NODE_CLASSES = {"plant": "aps_plant.plant_node:PlantNode", "cgm": "aps_cgm.cgm_node:CgmNode",
                "controller": "aps_controller.controller_node:ControllerNode",
                "pump": "aps_pump.pump_node:PumpNode",
                RECORDER: "aps_bag.recorder_node:RecorderNode",
                BRIDGE: "aps_viz.bridge_node:BridgeNode",
                "injector": "aps_bringup.injector:InjectorNode",
                "rogue": "aps_bringup.injector:InjectorNode"}


def node_module(name: str) -> str:
    """The module that runs node ``name`` as a process (``python -m <module>``)."""
    return NODE_CLASSES[name].partition(":")[0]


#: Which node of the closed loop publishes and subscribes what (counted data topics and the
#: lockstep topics).
GRAPH: dict[str, dict[str, list[str]]] = {
    "plant": {"pub": [CLOCK, PLANT_STATE, MEAL_ANNOUNCEMENT, sync_topic("plant")],
              "sub": [PUMP_DELIVERY, sync_topic("pump")]},
    "cgm": {"pub": [CGM_MEASUREMENT, SAFETY_EVENTS, sync_topic("cgm")],
            "sub": [PLANT_STATE, TRANSMISSION_REQUEST, MEAL_ANNOUNCEMENT, sync_topic("plant"),
                    sync_topic("controller")]},
    "controller": {"pub": [SCHEDULE, TRANSMISSION_REQUEST, SAFETY_EVENTS, ESTIMATE,
                           sync_topic("controller")],
                   "sub": [CGM_MEASUREMENT, PUMP_DELIVERY, MEAL_ANNOUNCEMENT, sync_topic("cgm"),
                           sync_topic("pump"), sync_topic("plant")]},
    "pump": {"pub": [PUMP_DELIVERY, SAFETY_EVENTS, sync_topic("pump")],
             "sub": [SCHEDULE, sync_topic("controller"), sync_topic("cgm")]},
}
#: Fault-injection processes: they follow the plant and publish on the modeled links.
INJECTOR_ENTRY = {"pub": [CGM_MEASUREMENT, SCHEDULE], "sub": [PLANT_STATE, CGM_MEASUREMENT]}
_LINKS = [CGM_MEASUREMENT, SCHEDULE, TRANSMISSION_REQUEST, PUMP_DELIVERY]
ROGUE_ENTRY = {"pub": [*_LINKS, MEAL_ANNOUNCEMENT],
               "sub": [*_LINKS, MEAL_ANNOUNCEMENT, PLANT_STATE]}

#: What a dead node's stand-in waits for before announcing step t: (upstream, offset) pairs,
#: i.e. the upstream must have finished step t + offset (mirrors each node's own barrier).
PROXY_NEEDS = {"cgm": (("plant", 0), ("controller", -1)),
               "controller": (("cgm", 0), ("pump", -1)), "pump": (("controller", 0),)}


def recorder_entry() -> dict[str, list[str]]:
    """The recorder's GRAPH entry."""
    return {"pub": [sync_topic(RECORDER)], "sub": [t for t, _, _ in GRAPH_TOPICS]}


def bridge_entry() -> dict[str, list[str]]:
    """The bridge's GRAPH entry: it subscribes to every topic, as the recorder."""
    return {"pub": [sync_topic(BRIDGE)], "sub": recorder_entry()["sub"]}


def injector_entry(role: str) -> dict[str, list[str]]:
    """The GRAPH entry of a fault-injection process (``injector`` or ``rogue``)."""
    entry = ROGUE_ENTRY if role == "rogue" else INJECTOR_ENTRY
    return {"pub": [*entry["pub"], sync_topic(role)], "sub": [*entry["sub"], sync_topic("plant")]}


def graph_for(mode: str, record: bool = False, viz: bool = False,
              injectors: tuple[str, ...] | list[str] = ()) -> dict[str, dict[str, list[str]]]:
    """The whole graph of one run: the loop (in realtime the pump also follows the plant's
    state), plus the recorder, the bridge and the fault injectors it starts."""
    graph = {k: {"pub": list(v["pub"]), "sub": list(v["sub"])} for k, v in GRAPH.items()}
    if mode == "realtime":
        graph["pump"]["sub"].append(PLANT_STATE)
    if record:
        graph[RECORDER] = recorder_entry()
    if viz:
        graph[BRIDGE] = bridge_entry()
    for role in injectors:
        graph[role] = injector_entry(role)
    return graph
