# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adult#004
sample_time_min: 5
A:
- - 0.9848276243040709
  - 0.0
- - 0.0
  - 0.0
B:
- - -4.281641176295263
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
  - 99.311117700164
  - 80.688882299836
  - 70.15794904154521
  - 75.83836666846472
input:
  lower:
  - -0.8878309321958999
  upper:
  - 2.6634927965876996
disturbance:
  lower:
  - -75.83836666846472
  upper:
  - 70.15794904154521
patient:
  name: adult#004
  gb_mg_dl: 150.688882299836
  basal_u_per_h: 0.8878309321958999
  cr_g_per_u: 16.0
  cf_mg_dl_per_u: 42.6533755134
  tdi_u_per_day: 33.8079423727
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.02661222635231059
    p1: 0.9544831306155368
    p2: 0.9544827440594563
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -282.19978611814025
  meal:
    Km: 0.22224910730001557
    q1: 0.964587648956995
    q2: 0.964587614861215
    d: 3
    input: g per step
  first_order:
    pe: 0.9848276243040709
    ke: -4.281641176295263
  nrmse:
    insulin_day_fit: 0.17817217765384716
    meal_day_fit: 0.2927538221229813
    validation_day: 0.359111437174535
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.99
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
        u: 0.9378
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 1.7757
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
        u: 2.5
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 3.75
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 3.125
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 3.125
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 4.6875
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 4.0625
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.4439
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 1.7757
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
