# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: child#004
sample_time_min: 5
A:
- - 0.9844081695161044
  - 0.0
- - 0.0
  - 0.0
B:
- - -14.11770872816759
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
  - 116.28391260006211
  - 63.71608739993789
  - -15.660877823141163
  - 70.40589259852773
input:
  lower:
  - -0.4922974548983638
  upper:
  - 1.4768923646950913
disturbance:
  lower:
  - -70.40589259852773
  upper:
  - -15.660877823141163
patient:
  name: child#004
  gb_mg_dl: 133.7160873999379
  basal_u_per_h: 0.4922974548983638
  cr_g_per_u: 25.0
  cf_mg_dl_per_u: 40.7235040865
  tdi_u_per_day: 19.8151389176
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.09266637845819534
    p1: 0.953224435113799
    p2: 0.9532245452654843
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -905.4555039415957
  meal:
    Km: 0.4192874246369746
    q1: 0.9639118921206415
    q2: 0.9639123258438731
    d: 7
    input: g per step
  first_order:
    pe: 0.9844081695161044
    ke: -14.11770872816759
  nrmse:
    insulin_day_fit: 0.3366713978767161
    meal_day_fit: 0.5773667005720996
    validation_day: 0.7390379358879297
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.55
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
        u: 0.9822
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 0.9846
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
        u_per_h: 0.2461
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 0.9846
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
