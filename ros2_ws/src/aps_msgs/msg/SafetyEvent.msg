# A safety-relevant event reported by any node.

uint8 FALLBACK_BASAL=0           # pump fell back to the basal (zero-deviation) input
uint8 STATE_OUTSIDE_INVARIANT=1  # measured or true state left the (maximal) robust control invariant set
uint8 REJECTED_MESSAGE=2         # a message failed authentication or a freshness/sequence check
uint8 MISSED_TRANSMISSION=3      # an expected CGM transmission did not arrive at its step
uint8 INPUT_CLIPPED=4            # an input was clipped to its admissible bounds
uint8 INFEASIBLE=5               # the controller's optimization problem was infeasible
uint8 SLEEP_REFUSED=6            # the CGM refused a sleep longer than its maximum (capped it)
uint8 GUARD_WAKE=7               # a CGM sample left the guard's tube: the CGM transmitted at once
uint8 OTHER=255                  # anything else; see `reason`

# Why (`code`): a REJECTED_MESSAGE's refusal, an INPUT_CLIPPED's cause (aps_common.reasons);
# the monitor counts these, never the text of `reason`.
uint8 CODE_NONE=0                # no code (the other kinds)
uint8 CODE_UNAUTHENTICATED=1     # authentication tag invalid or missing
uint8 CODE_NON_FINITE=2          # a non-finite value
uint8 CODE_GLUCOSE_OUT_OF_RANGE=3  # the newest glucose outside the sensor's range
uint8 CODE_NO_SAMPLES=4          # a transmission without samples
uint8 CODE_SAMPLES_OUT_OF_ORDER=5  # sample steps not increasing
uint8 CODE_CONFLICTING_SAMPLE=6  # a resent sample that changed
uint8 CODE_WRONG_LAST_SAMPLE=7   # the last sample is not of the transmission's step
uint8 CODE_STALE_OR_REPEATED=8   # an old sequence number, or a step outside the freshness window
uint8 CODE_PAST_START=9          # a schedule starting at a step already past
uint8 CODE_OUTSIDE_U=10          # an input outside U
uint8 CODE_WRONG_INPUT_DIM=11    # a schedule of the wrong input dimension
uint8 CODE_LATE=12               # a measurement that arrived steps late
uint8 CODE_UNEXPECTED_ACK=13     # a request acknowledging another transmission
uint8 CODE_MALFORMED=14          # unreadable content
uint8 CODE_NODE_NOT_ACTIVE=15    # the receiving node was not active
uint8 CODE_BOLUS_LIMITED=16      # INPUT_CLIPPED: a bolus held to the patient's limits
uint8 CODE_OTHER=255             # anything else; see `reason`

builtin_interfaces/Time stamp    # simulated time of the event
int64 step                       # 5-min step index of the event

string source_node               # name of the node that reports the event
uint8 kind                       # one of the constants above
string reason                    # human-readable detail
uint8 code                       # CODE_* (CODE_NONE where the kind has none)
string topic                     # REJECTED_MESSAGE: the topic of the refused message ("" if none)
uint32 count                     # refusals this event stands for: 1, more for an aggregate (RejectionBudget); 0 in older bags means 1
