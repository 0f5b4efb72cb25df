# One CGM sample sent by the sensor node (aps_cgm) to the controller at a transmission step.

builtin_interfaces/Time stamp  # simulated time of the sample (not wall-clock time)
int64 step                     # 5-min step index k of the sample (0 = start of the run)

float64 glucose_mg_dl          # absolute blood glucose [mg/dL] = 110 + deviation
float64[] state                # measured state vector x_k, deviation from 110 mg/dL [mg/dL]
uint32 transmission_index      # count of transmissions so far; the first transmission carries 0
uint64 sequence                # per-publisher message counter, monotonic
