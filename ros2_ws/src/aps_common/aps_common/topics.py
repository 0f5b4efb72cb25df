"""Topic names and QoS of the APS node graph, in one place.

Modeled network links (what a real AP would send over the air):
  CGM -> controller       ``/cgm/measurement``                 (CgmMeasurement)
  controller -> CGM       ``/controller/transmission_request`` (TransmissionRequest)
  controller -> pump      ``/controller/schedule``             (InsulinSchedule)
  pump -> controller       ``/pump/delivery``                   (PumpDelivery: delivery reports)
  patient -> controller    ``/meal/announcement``               (MealAnnouncement: the carbs the
                                                                 patient counted; it also wakes
                                                                 the CGM for a sample)
Emulation-only topics: the plant's truth, the controller's state estimate, safety events, the
lockstep barrier, ``/clock`` and the latched run description.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CLOCK = "/clock"
PLANT_STATE = "/plant/state"
CGM_MEASUREMENT = "/cgm/measurement"
TRANSMISSION_REQUEST = "/controller/transmission_request"
SCHEDULE = "/controller/schedule"
PUMP_DELIVERY = "/pump/delivery"
ESTIMATE = "/controller/estimate"
SAFETY_EVENTS = "/safety/events"
SYNC = "/sim/sync"  # prefix: each node announces its steps on /sim/sync/<node>
RUN_INFO = "/run/info"
MEAL_ANNOUNCEMENT = "/meal/announcement"  # published by the plant (the patient's phone)
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray of every node (aps_common.diagnostics)

#: Data and lockstep topics: reliable and transient-local with a deep history, so nothing is
#: lost in a run and a node restarted mid-run still receives the recent messages it needs
#: (it ignores those older than the step it resumes at).
HISTORY_DEPTH = 1000
DATA_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=HISTORY_DEPTH, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Latched topics (run description, start signal): late joiners still get the last message.
LATCHED_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST, depth=1,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The nodes of the closed loop.
NODES = ("plant", "cgm", "controller", "pump")


def sync_topic(node: str) -> str:
    """The lockstep topic on which ``node`` announces its finished steps."""
    return f"{SYNC}/{node}"


#: (topic, type name, latched) of every topic the graph uses; recorders subscribe to these.
GRAPH_TOPICS: list[tuple[str, str, bool]] = [
    (CLOCK, "rosgraph_msgs/msg/Clock", False),
    (PLANT_STATE, "aps_msgs/msg/PlantState", False),
    (CGM_MEASUREMENT, "aps_msgs/msg/CgmMeasurement", False),
    (TRANSMISSION_REQUEST, "aps_msgs/msg/TransmissionRequest", False),
    (SCHEDULE, "aps_msgs/msg/InsulinSchedule", False),
    (PUMP_DELIVERY, "aps_msgs/msg/PumpDelivery", False),
    (ESTIMATE, "aps_msgs/msg/StateEstimate", False),
    (MEAL_ANNOUNCEMENT, "aps_msgs/msg/MealAnnouncement", False),
    (SAFETY_EVENTS, "aps_msgs/msg/SafetyEvent", False),
    (DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", False),
    *((sync_topic(n), "aps_msgs/msg/StepSync", False) for n in NODES),
    (RUN_INFO, "aps_msgs/msg/RunInfo", True),
]
