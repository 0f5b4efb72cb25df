# Pump -> plant: the input actually delivered at one step.

uint8 SOURCE_SCHEDULE=0        # input taken from the current InsulinSchedule
uint8 SOURCE_FALLBACK=1        # schedule exhausted, missing or rejected: fallback (basal) input

builtin_interfaces/Time stamp  # simulated time of the delivery
int64 step                     # 5-min step index of the delivery

float64[] input                # delivered input u_k, m values, deviation from basal [model units per 5-min step]
uint8 source                   # one of SOURCE_*
uint64 schedule_sequence       # `sequence` of the InsulinSchedule the input came from (last accepted one if fallback)
uint64 sequence                # per-pump report counter, monotonic
uint8[] auth_tag               # HMAC-SHA256 of the content with the pump's key
