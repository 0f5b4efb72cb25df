# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: child#009
sample_time_min: 5
A:
- - 0.9810343928722262
  - 0.0
- - 0.0
  - 0.0
B:
- - -8.116732983776647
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
  - 112.72739699997939
  - 67.27260300002061
  - 12.600314931483808
  - 67.53265748483514
input:
  lower:
  - -0.3914254593805532
  upper:
  - 1.1742763781416596
disturbance:
  lower:
  - -67.53265748483514
  upper:
  - 12.600314931483808
patient:
  name: child#009
  gb_mg_dl: 137.2726030000206
  basal_u_per_h: 0.3914254593805532
  cr_g_per_u: 25.0
  cf_mg_dl_per_u: 35.3170388027
  tdi_u_per_day: 17.3942110251
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.07882763976096285
    p1: 0.9431035428243204
    p2: 0.9431029965111092
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -427.97116533592236
  meal:
    Km: 0.3372858538098897
    q1: 0.9516795453066736
    q2: 0.9516782525610501
    d: 3
    input: g per step
  first_order:
    pe: 0.9810343928722262
    ke: -8.116732983776647
  nrmse:
    insulin_day_fit: 0.2679732160591663
    meal_day_fit: 0.2705609530098329
    validation_day: 0.3668649603105282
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
        u: 1.1326
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 0.7829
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
        u_per_h: 0.1957
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 0.7829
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
