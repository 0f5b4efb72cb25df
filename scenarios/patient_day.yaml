# One simulated day for a simglucose (UVa/Padova) virtual patient: unannounced meals from
# simglucose's own RandomScenario generator (breakfast, lunch and dinner with probability
# 0.95, three snacks with probability 0.3; times and grams drawn from truncated normals),
# seeded, plus the seeded GuardianRT CGM noise. The same seed gives the same meals and the
# same sensor noise for every patient and policy (a paired comparison). Schema:
# aps_plant.patient.PatientScenario.
name: patient_day
seed: 1
sensor: GuardianRT
meals:
  random: true
