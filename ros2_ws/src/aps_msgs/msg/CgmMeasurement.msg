# One CGM transmission (aps_cgm -> controller) at a self-triggered instant: the glucose samples
# the CGM took since the last transmission the controller acknowledged (real CGMs backfill
# missed readings on reconnection). One message per transmission, however many samples.

builtin_interfaces/Time stamp  # simulated time of the newest sample (not wall-clock time)
int64 step                     # step of the newest sample = the transmission step

CgmSample[] samples            # oldest first, steps strictly increasing, the last at `step`
uint32 transmission_index      # count of transmissions so far; the first transmission carries 0
uint64 sequence                # per-publisher message counter, monotonic
uint8[] auth_tag               # HMAC-SHA256 of the content with the CGM's key (aps_common.auth)
