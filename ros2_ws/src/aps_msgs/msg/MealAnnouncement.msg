# Patient (phone or pump UI) -> controller: a meal announced before it is eaten (hybrid closed
# loop). Published on /meal/announcement, never through the CGM. The carbohydrate is the
# patient's own count (a seeded carb-counting error in simulation), not the true amount.

builtin_interfaces/Time stamp  # simulated time of the announcement
int64 step                     # 5-min step in which the meal starts
int64 meal_minute              # minute from the start of the run at which the meal starts
float64 carbs_g                # announced carbohydrate [g], >= 0
uint64 sequence                # per-announcer message counter, monotonic
uint8[] auth_tag               # HMAC-SHA256 of the content with the announcer's key (the plant's
                               # in the emulation, standing in for the patient's phone)
