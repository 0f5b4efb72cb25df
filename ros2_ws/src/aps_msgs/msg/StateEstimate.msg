# Controller -> monitor/bag (emulation and diagnostics, not a radio link): the controller's
# state estimate at a transmission, built from glucose samples and delivered inputs.

builtin_interfaces/Time stamp  # simulated time of the estimated step
int64 step                     # step of the estimate (the transmission step)

float64[] state                # estimated state x_hat_k, deviation from 110 mg/dL [mg/dL]
string estimator               # estimator kind (exact, kalman, deadbeat)
uint32 assumed_inputs          # inputs taken from the schedule because no delivery report came
uint32 samples_used            # glucose samples the estimate has consumed so far
bool inside_invariant          # x_hat_k in C∞ (the controller's own judgement)
