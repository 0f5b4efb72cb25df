# A safety-relevant event reported by any node.

uint8 FALLBACK_BASAL=0           # pump fell back to the basal (zero-deviation) input
uint8 STATE_OUTSIDE_INVARIANT=1  # measured or true state left the (maximal) robust control invariant set
uint8 REJECTED_MESSAGE=2         # a message failed authentication or a freshness/sequence check
uint8 MISSED_TRANSMISSION=3      # an expected CGM transmission did not arrive at its step
uint8 INPUT_CLIPPED=4            # an input was clipped to its admissible bounds
uint8 INFEASIBLE=5               # the controller's optimization problem was infeasible
uint8 SLEEP_REFUSED=6            # the CGM refused a sleep longer than its maximum (capped it)
uint8 OTHER=255                  # anything else; see `reason`

builtin_interfaces/Time stamp    # simulated time of the event
int64 step                       # 5-min step index of the event

string source_node               # name of the node that reports the event
uint8 kind                       # one of the constants above
string reason                    # human-readable detail
