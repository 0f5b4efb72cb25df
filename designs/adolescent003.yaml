# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adolescent#003
sample_time_min: 5
A:
- - 0.9880057337233598
  - 0.0
- - 0.0
  - 0.0
B:
- - -4.482745263472713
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
  - 104.1
  - 75.9
  - 59.71650515830913
  - 76.40758335628443
input:
  lower:
  - -0.647797008001608
  upper:
  - 1.943391024004824
disturbance:
  lower:
  - -76.40758335628443
  upper:
  - 59.71650515830913
patient:
  name: adolescent#003
  gb_mg_dl: 145.9
  basal_u_per_h: 0.647797008001608
  cr_g_per_u: 23.0
  cf_mg_dl_per_u: 33.5259913553
  tdi_u_per_day: 24.2427803659
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.01981443546456249
    p1: 0.9420714809663397
    p2: 0.9697476266359877
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -373.7406824295043
  meal:
    Km: 0.19025965977059797
    q1: 0.9669212862402006
    q2: 0.966921338667838
    d: 4
    input: g per step
  first_order:
    pe: 0.9880057337233598
    ke: -4.482745263472713
  nrmse:
    insulin_day_fit: 0.043708246469533724
    meal_day_fit: 0.17662942772790338
    validation_day: 0.255048876315857
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.95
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
        u: 1.1931
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 1.2956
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
        u_per_h: 0.3239
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 1.2956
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
