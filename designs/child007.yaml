# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: child#007
sample_time_min: 5
A:
- - 0.983101430004175
  - 0.0
- - 0.0
  - 0.0
B:
- - -3.7936683247497207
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
  - 116.5998321001789
  - 63.4001678998211
  - -6.550613889234995
  - 64.26895204043257
input:
  lower:
  - -0.46720224468473925
  upper:
  - 1.4016067340542178
disturbance:
  lower:
  - -64.26895204043257
  upper:
  - -6.550613889234995
patient:
  name: child#007
  gb_mg_dl: 133.4001678998211
  basal_u_per_h: 0.46720224468473925
  cr_g_per_u: 8.0
  cf_mg_dl_per_u: 24.9969862972
  tdi_u_per_day: 36.2128538724
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.029249808866294566
    p1: 0.949304541463886
    p2: 0.9493041642859091
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -224.49641157133436
  meal:
    Km: 0.381716746173034
    q1: 0.9622235791155793
    q2: 0.9622233443371396
    d: 8
    input: g per step
  first_order:
    pe: 0.983101430004175
    ke: -3.7936683247497207
  nrmse:
    insulin_day_fit: 0.2522583707522562
    meal_day_fit: 0.8766594625137502
    validation_day: 0.8919998517270072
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
        u: 1.6002
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 0.9344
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
        u: 5.0
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 7.5
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 6.25
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 6.25
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 9.375
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 8.125
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.2336
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 0.9344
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
