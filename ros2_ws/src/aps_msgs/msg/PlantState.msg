# Plant (patient) -> CGM, monitor and bag, once per step: physical quantities of the emulated
# patient. Only `cgm_mg_dl` reaches the controller (through the CGM); the rest is the truth
# the monitor and the bag judge the run on.

builtin_interfaces/Time stamp  # simulated time of this step
int64 step                     # 5-min step index k

float64[] state                # true model state x_k, deviation from 110 mg/dL [mg/dL]; empty
                               # where the plant has no such state (simglucose patients)
float64[] disturbance          # disturbance w_k applied at this step [model units; grams for patients]
float64[] input                # input u_{k-1} applied at the previous step [model units per 5-min step]
float64 glucose_mg_dl          # true (blood) glucose [mg/dL]
float64 cgm_mg_dl              # what the CGM's sensor reads at this step [mg/dL] (noise included)
