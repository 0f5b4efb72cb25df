# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: child#008
sample_time_min: 5
A:
- - 0.9869285479122356
  - 0.0
- - 0.0
  - 0.0
B:
- - -4.557911878600908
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
  - 98.69112609992305
  - 81.30887390007695
  - 34.92022907232058
  - 112.30887390007695
input:
  lower:
  - -0.3400456302164084
  upper:
  - 1.0201368906492252
disturbance:
  lower:
  - -112.30887390007695
  upper:
  - 34.92022907232058
patient:
  name: child#008
  gb_mg_dl: 151.30887390007695
  basal_u_per_h: 0.3400456302164084
  cr_g_per_u: 15.0
  cf_mg_dl_per_u: 30.8823307429
  tdi_u_per_day: 21.4944284585
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.021027002159555327
    p1: 0.960785622033357
    p2: 0.9607856545883727
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -348.6920847047566
  meal:
    Km: 0.8415708158950853
    q1: 0.9331246274218278
    q2: 0.9590420238209116
    d: 5
    input: g per step
  first_order:
    pe: 0.9869285479122356
    ke: -4.557911878600908
  nrmse:
    insulin_day_fit: 0.1382231550932258
    meal_day_fit: 0.15696918806631963
    validation_day: 0.2119444347545431
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.6
  alpha: 6
  alpha_cap: 6
  facets: 6
  vertices: 6
  status: ok-below-basal
  state: 'z = (e, r): e insulin effect of temp basal, r = CGM - Gb - e'
experiments:
  insulin:
    description: 'insulin: bolus 40/CF at 1 h, 2x basal 9-11 h, suspend 16-18 h'
    events:
    - bolus:
        step: 12
        u: 1.2952
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 0.6801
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
        u: 2.6667
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 4.0
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 3.3333
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 3.3333
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 5.0
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 4.3333
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.17
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 0.6801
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
