# One glucose sample of the CGM (what a real CGM measures: glucose, not the model state).

uint8 QUALITY_OK=0             # a regular reading
uint8 QUALITY_CLIPPED=1        # the reading is at the sensor's range limit (true value beyond it)
uint8 QUALITY_BACKFILL=2       # sent before in a transmission not yet acknowledged (a resend)

int64 step                     # 5-min step index k at which the sample was taken
float64 glucose_mg_dl          # sensor glucose [mg/dL], absolute
uint8 quality                  # one of QUALITY_*
