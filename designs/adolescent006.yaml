# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adolescent#006
sample_time_min: 5
A:
- - 0.9761375048613252
  - 0.0
- - 0.0
  - 0.0
B:
- - -1.9177711161093165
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
  - 115.33000000000001
  - 64.66999999999999
  - 64.67040762563508
  - 56.50439851810893
input:
  lower:
  - -0.8754110000010145
  upper:
  - 2.6262330000030434
disturbance:
  lower:
  - -56.50439851810893
  upper:
  - 64.67040762563508
patient:
  name: adolescent#006
  gb_mg_dl: 134.67
  basal_u_per_h: 0.8754110000010145
  cr_g_per_u: 7.0
  cf_mg_dl_per_u: 17.6966328214
  tdi_u_per_day: 49.5812925714
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.02948439653411312
    p1: 0.9284122560663967
    p2: 0.9284126438420651
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -80.36758540816287
  meal:
    Km: 0.35206329883131116
    q1: 0.9471030317157527
    q2: 0.9471027401096173
    d: 5
    input: g per step
  first_order:
    pe: 0.9761375048613252
    ke: -1.9177711161093165
  nrmse:
    insulin_day_fit: 0.1827116218336355
    meal_day_fit: 0.43731377773321256
    validation_day: 0.47832582309929816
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
        u: 2.2603
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 1.7508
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
        u: 5.7143
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 8.5714
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 7.1429
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 7.1429
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 10.7143
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 9.2857
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.4377
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 1.7508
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
