# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adult#009
sample_time_min: 5
A:
- - 0.9917851988231182
  - 0.0
- - 0.0
  - 0.0
B:
- - -0.7902609233191289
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
  - 104.92000000000002
  - 75.07999999999998
  - 23.136642792069125
  - 71.09328689016407
input:
  lower:
  - -1.1338117880026402
  upper:
  - 3.4014353640079205
disturbance:
  lower:
  - -71.09328689016407
  upper:
  - 23.136642792069125
patient:
  name: adult#009
  gb_mg_dl: 145.07999999999998
  basal_u_per_h: 1.1338117880026402
  cr_g_per_u: 5.0
  cf_mg_dl_per_u: 7.64317583896
  tdi_u_per_day: 67.211482912
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.002698122739956434
    p1: 0.9152655404173854
    p2: 0.9818065905466836
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -96.19964090465065
  meal:
    Km: 0.10476605689378837
    q1: 0.9757304976026225
    q2: 0.975730601697095
    d: 4
    input: g per step
  first_order:
    pe: 0.9917851988231182
    ke: -0.7902609233191289
  nrmse:
    insulin_day_fit: 0.038052145434552834
    meal_day_fit: 0.5058796429854953
    validation_day: 0.7242384645648853
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.75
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
        u: 5.2334
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 2.2676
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
        u: 8.0
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 12.0
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 10.0
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 10.0
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 15.0
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 13.0
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.5669
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 2.2676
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
