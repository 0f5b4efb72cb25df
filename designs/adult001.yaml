# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adult#001
sample_time_min: 5
A:
- - 0.992462110907943
  - 0.0
- - 0.0
  - 0.0
B:
- - -0.8490324315544285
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
  - 111.44
  - 68.56
  - 36.27538471226515
  - 66.71831073170196
input:
  lower:
  - -1.26736049999552
  upper:
  - 3.80208149998656
disturbance:
  lower:
  - -66.71831073170196
  upper:
  - 36.27538471226515
patient:
  name: adult#001
  gb_mg_dl: 138.56
  basal_u_per_h: 1.26736049999552
  cr_g_per_u: 10.0
  cf_mg_dl_per_u: 8.77310657487
  tdi_u_per_day: 50.416652
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.0019820490594609362
    p1: 0.987347149174015
    p2: 0.9627071359725017
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -112.63530428553155
  meal:
    Km: 0.09288389466546357
    q1: 0.9701434057403051
    q2: 0.9701427234904225
    d: 3
    input: g per step
  first_order:
    pe: 0.992462110907943
    ke: -0.8490324315544285
  nrmse:
    insulin_day_fit: 0.04754863375073338
    meal_day_fit: 0.26502174507407766
    validation_day: 0.39769608049086513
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
        u: 4.5594
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 2.5347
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
        u: 4.0
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 6.0
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 5.0
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 5.0
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 7.5
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 6.5
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.6337
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 2.5347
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
