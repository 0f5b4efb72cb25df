# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adult#003
sample_time_min: 5
A:
- - 0.9844038987443491
  - 0.0
- - 0.0
  - 0.0
B:
- - -2.010445648671528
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
  - 102.9
  - 77.1
  - 45.54654682072738
  - 65.28674347039903
input:
  lower:
  - -1.4253123499996172
  upper:
  - 4.275937049998852
disturbance:
  lower:
  - -65.28674347039903
  upper:
  - 45.54654682072738
patient:
  name: adult#003
  gb_mg_dl: 147.1
  basal_u_per_h: 1.4253123499996172
  cr_g_per_u: 9.0
  cf_mg_dl_per_u: 17.9345522688
  tdi_u_per_day: 56.4297186222
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.013203473346604697
    p1: 0.953211637548882
    p2: 0.9532117255750747
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -128.90693742726793
  meal:
    Km: 0.14804270035472575
    q1: 0.9689671217663116
    q2: 0.9689672051956849
    d: 4
    input: g per step
  first_order:
    pe: 0.9844038987443491
    ke: -2.010445648671528
  nrmse:
    insulin_day_fit: 0.17709426286970723
    meal_day_fit: 0.7093790764976748
    validation_day: 0.6895695289778134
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
        u: 2.2303
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 2.8506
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
        u: 4.4444
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 6.6667
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 5.5556
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 5.5556
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 8.3333
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 7.2222
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.7127
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 2.8506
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
