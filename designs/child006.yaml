# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: child#006
sample_time_min: 5
A:
- - 0.9847696348756397
  - 0.0
- - 0.0
  - 0.0
B:
- - -7.516052293536704
- - 0.0
E:
- - 0.0
- - 1.0
C:
- - 1.0
  - 1.0
state:
  H:
  - - 1.0
    - 1.0
  - - -1.0
    - -1.0
  - - 0.0
    - 1.0
  - - 0.0
    - -1.0
  h:
  - 107.99942310013776
  - 72.00057689986224
  - 39.469078466098836
  - 72.7061791913066
input:
  lower:
  - -0.4040709003259622
  upper:
  - 1.2122127009778867
disturbance:
  lower:
  - -72.7061791913066
  upper:
  - 39.469078466098836
patient:
  name: child#006
  gb_mg_dl: 142.00057689986224
  basal_u_per_h: 0.4040709003259622
  cr_g_per_u: 19.0
  cf_mg_dl_per_u: 39.9807063565
  tdi_u_per_day: 20.2240173973
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.04707325039227101
    p1: 0.9543090091964521
    p2: 0.954308852341973
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -493.4912743171944
  meal:
    Km: 0.39705714940246034
    q1: 0.9620409425380169
    q2: 0.9620412673227045
    d: 5
    input: g per step
  first_order:
    pe: 0.9847696348756397
    ke: -7.516052293536704
  nrmse:
    insulin_day_fit: 0.17870754690923527
    meal_day_fit: 0.41253399856669504
    validation_day: 0.5172832731194611
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.7
  alpha: 6
  alpha_cap: 6
  facets: 6
  vertices: 6
  status: ok
  state: 'z = (e, r): e insulin effect of temp basal, r = CGM - Gb - e'
experiments:
  insulin:
    description: 'insulin: bolus 40/CF at 1 h, 2x basal 9-11 h, suspend 16-18 h'
    events:
    - bolus:
        step: 12
        u: 1.0005
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 0.8081
    - temp_basal:
        step: 192
        steps: 24
        u_per_h: 0.0
  meal:
    description: meals 40/60/50 g at 2/8/15 h with bolus carbs/CR
    events:
    - meal:
        step: 24
        g: 40.0
    - bolus:
        step: 24
        u: 2.1053
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 3.1579
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 2.6316
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 2.6316
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 3.9474
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 3.4211
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.202
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 0.8081
  residual:
    description: "residual: 5 days RandomScenario(seed=1000), announced \xB120%, IOB-aware bolus, GuardianRT"
    days: 5
    seed: 1000
    cgm_sensor: GuardianRT
    pump: Insulet
versions:
  simglucose: 0.2.11
  numpy: 2.4.6
  scipy: 1.17.1
  patient_rhs: aps_plant.patient_ode
