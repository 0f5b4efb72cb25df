# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adolescent#007
sample_time_min: 5
A:
- - 0.9867118847040709
  - 0.0
- - 0.0
  - 0.0
B:
- - -1.2395070720839794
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
  - 104.83999999999997
  - 75.16000000000003
  - 97.17143701059803
  - 73.33418193223534
input:
  lower:
  - -0.7765859999998744
  upper:
  - 2.3297579999996234
disturbance:
  lower:
  - -73.33418193223534
  upper:
  - 97.17143701059803
patient:
  name: adolescent#007
  gb_mg_dl: 145.16000000000003
  basal_u_per_h: 0.7765859999998744
  cr_g_per_u: 8.0
  cf_mg_dl_per_u: 12.4931832305
  tdi_u_per_day: 43.638064
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.009103279435898089
    p1: 0.9778335519532642
    p2: 0.9336473805130848
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -93.27937367187882
  meal:
    Km: 0.47250869866676304
    q1: 0.9447471662650835
    q2: 0.9447462142309097
    d: 7
    input: g per step
  first_order:
    pe: 0.9867118847040709
    ke: -1.2395070720839794
  nrmse:
    insulin_day_fit: 0.10945209039461726
    meal_day_fit: 0.18605072556423033
    validation_day: 0.1990364635073253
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
        u: 3.2017
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 1.5532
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
        u_per_h: 0.3883
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 1.5532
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
