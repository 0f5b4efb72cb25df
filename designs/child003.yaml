# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: child#003
sample_time_min: 5
A:
- - 0.9907460719396843
  - 0.0
- - 0.0
  - 0.0
B:
- - -4.635353150837667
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
  - 116.16892690005636
  - 63.83107309994364
  - 82.66376069599104
  - 94.83107309994364
input:
  lower:
  - -0.2887902786915782
  upper:
  - 0.8663708360747346
disturbance:
  lower:
  - -94.83107309994364
  upper:
  - 82.66376069599104
patient:
  name: child#003
  gb_mg_dl: 133.83107309994364
  basal_u_per_h: 0.2887902786915782
  cr_g_per_u: 22.0
  cf_mg_dl_per_u: 31.0525488428
  tdi_u_per_day: 16.0218757795
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.07218441176407818
    p1: 0.9889569153100515
    p2: 0.8857652710867149
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -500.90654699551976
  meal:
    Km: 0.4927262813379436
    q1: 0.898703580728741
    q2: 0.9811744345528234
    d: 4
    input: g per step
  first_order:
    pe: 0.9907460719396843
    ke: -4.635353150837667
  nrmse:
    insulin_day_fit: 0.17021114017614047
    meal_day_fit: 0.4270587211574187
    validation_day: 0.5387316823630953
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.7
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
        u: 1.2881
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 0.5776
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
        u: 1.8182
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 2.7273
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 2.2727
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 2.2727
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 3.4091
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 2.9545
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.1444
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 0.5776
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
