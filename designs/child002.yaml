# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: child#002
sample_time_min: 5
A:
- - 0.9884523850971655
  - 0.0
- - 0.0
  - 0.0
B:
- - -6.4095096884417035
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
  - 106.60747059989004
  - 73.39252940010996
  - 21.31666335097401
  - 75.80312050917894
input:
  lower:
  - -0.39509102942391405
  upper:
  - 1.1852730882717422
disturbance:
  lower:
  - -75.80312050917894
  upper:
  - 21.31666335097401
patient:
  name: child#002
  gb_mg_dl: 143.39252940010996
  basal_u_per_h: 0.39509102942391405
  cr_g_per_u: 23.0
  cf_mg_dl_per_u: 36.9153947641
  tdi_u_per_day: 18.1778368801
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.030091459159005608
    p1: 0.928564006813622
    p2: 0.9724515719690315
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -555.050522759328
  meal:
    Km: 0.23508718143727095
    q1: 0.9682668838028691
    q2: 0.9682668067167819
    d: 7
    input: g per step
  first_order:
    pe: 0.9884523850971655
    ke: -6.4095096884417035
  nrmse:
    insulin_day_fit: 0.07259670737308006
    meal_day_fit: 0.27073481808269145
    validation_day: 0.4184312288074552
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.65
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
        u: 1.0836
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 0.7902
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
        u: 1.7391
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 2.6087
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 2.1739
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 2.1739
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 3.2609
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 2.8261
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.1975
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 0.7902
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
