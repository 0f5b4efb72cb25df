# Controller -> CGM: acknowledges a measurement and tells when to transmit next.

builtin_interfaces/Time stamp  # simulated time at which the request was issued
int64 step                     # 5-min step index at which the request was issued

int64 next_transmission_step   # step index at which the CGM must transmit next
uint64 sequence                # request counter, monotonic
uint64 acknowledged_sequence   # `sequence` of the CgmMeasurement being acknowledged

# The CGM-side guard's tube (aps_cgm.guard; policies `...+guard`): element i bounds the CGM
# sample of step `step` + 1 + i, for the steps of the sleep before `next_transmission_step`;
# a sample outside [lower, upper] makes the CGM transmit at once. NaN in both: no CGM value
# is consistent with the guarantee at that step (the step is not checked). Empty: no guard.
float64[] tube_lower_mg_dl     # lower bounds [mg/dL of CGM]
float64[] tube_upper_mg_dl     # upper bounds [mg/dL of CGM], as many as lower bounds
uint8[] auth_tag               # HMAC-SHA256 of every field above (the tube included)
                               # with the controller's key
