# An open-loop insulin schedule computed by the controller, sent to the pump.

builtin_interfaces/Time stamp  # simulated time at which the schedule was computed
int64 step                     # 5-min step index at which the schedule was computed

int64 start_step               # step index of the first input in `inputs`
uint32 input_dim               # m, number of inputs per step
# horizon*m values, row-major: inputs[i*m + j] is input j at step start_step + i (horizon = len/m);
# insulin deviation from basal [model units per 5-min step]
float64[] inputs
int64 next_transmission_step   # step index at which the next CGM transmission is due
uint64 sequence                # schedule counter, monotonic
string policy                  # name of the transmission scheduling policy that produced it
uint8[] auth_tag               # HMAC-SHA256 tag (32 bytes); empty if unauthenticated
