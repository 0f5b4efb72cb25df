# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adult#002
sample_time_min: 5
A:
- - 0.9897764748723363
  - 0.0
- - 0.0
  - 0.0
B:
- - -0.8113047776639253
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
  - 113.54999999999998
  - 66.45000000000002
  - 24.81918290422441
  - 65.94111068499572
input:
  lower:
  - -1.36953236999964
  upper:
  - 4.10859710999892
disturbance:
  lower:
  - -65.94111068499572
  upper:
  - 24.81918290422441
patient:
  name: adult#002
  gb_mg_dl: 136.45000000000002
  basal_u_per_h: 1.36953236999964
  cr_g_per_u: 8.0
  cf_mg_dl_per_u: 9.21276345633
  tdi_u_per_day: 57.86877688
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.00622812562753608
    p1: 0.9859206458998356
    p2: 0.9253386851694566
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -79.35665707600494
  meal:
    Km: 0.13446453790671878
    q1: 0.9598559594603062
    q2: 0.9598572448948377
    d: 7
    input: g per step
  first_order:
    pe: 0.9897764748723363
    ke: -0.8113047776639253
  nrmse:
    insulin_day_fit: 0.1261350519114948
    meal_day_fit: 0.2184261693333347
    validation_day: 0.3432441284819272
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.98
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
        u: 4.3418
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 2.7391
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
        u_per_h: 0.6848
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 2.7391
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
