# Plant (patient model) state published once per step.

builtin_interfaces/Time stamp  # simulated time of this step
int64 step                     # 5-min step index k

float64[] state                # true state x_k, deviation from 110 mg/dL [mg/dL]
float64[] disturbance          # disturbance w_k applied at this step [model units]
float64[] input                # input u_{k-1} applied at the previous step [model units per 5-min step]
float64 glucose_mg_dl          # absolute blood glucose [mg/dL] = 110 + glucose deviation
