# Seven simulated days for a simglucose (UVa/Padova) virtual patient, hybrid closed loop:
# simglucose's RandomScenario meals (a new day every 24 h from the seed), each announced to the
# controller on /meal/announcement with a seeded carb-counting error uniform in ±20 %, and the
# seeded GuardianRT CGM noise. Same seed: same meals, errors and noise for every patient and
# policy (paired comparison). Schema: aps_plant.patient.PatientScenario.
name: patient_week
seed: 1
sensor: GuardianRT
meals:
  random: true
announce: true
carb_error: 0.2
