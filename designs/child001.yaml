# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: child#001
sample_time_min: 5
A:
- - 0.9832338683922384
  - 0.0
- - 0.0
  - 0.0
B:
- - -15.78537517244952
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
  - 108.7953395999453
  - 71.2046604000547
  - 49.68650364322295
  - 75.70653387956885
input:
  lower:
  - -0.39470536560026065
  upper:
  - 1.184116096800782
disturbance:
  lower:
  - -75.70653387956885
  upper:
  - 49.68650364322295
patient:
  name: child#001
  gb_mg_dl: 141.2046604000547
  basal_u_per_h: 0.39470536560026065
  cr_g_per_u: 25.0
  cf_mg_dl_per_u: 42.7177301243
  tdi_u_per_day: 17.4729287744
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.11980761262808798
    p1: 0.9497015660767107
    p2: 0.9497016247266945
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -941.5037136617674
  meal:
    Km: 0.4658226959213889
    q1: 0.9653899157075447
    q2: 0.9653893518834004
    d: 4
    input: g per step
  first_order:
    pe: 0.9832338683922384
    ke: -15.78537517244952
  nrmse:
    insulin_day_fit: 0.46522030482692645
    meal_day_fit: 0.508586921112287
    validation_day: 0.587868757235818
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.85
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
        u: 0.9364
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 0.7894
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
        u: 1.6
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 2.4
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 2.0
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 2.0
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 3.0
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 2.6
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.1974
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 0.7894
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
