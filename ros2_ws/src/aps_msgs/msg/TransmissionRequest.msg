# Controller -> CGM: acknowledges a measurement and tells when to transmit next.

builtin_interfaces/Time stamp  # simulated time at which the request was issued
int64 step                     # 5-min step index at which the request was issued

int64 next_transmission_step   # step index at which the CGM must transmit next
uint64 sequence                # request counter, monotonic
uint64 acknowledged_sequence   # `sequence` of the CgmMeasurement being acknowledged
uint8[] auth_tag               # HMAC-SHA256 of the content with the controller's key
