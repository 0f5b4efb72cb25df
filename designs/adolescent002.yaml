# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adolescent#002
sample_time_min: 5
A:
- - 0.987662372975996
  - 0.0
- - 0.0
  - 0.0
B:
- - -1.3327013643199732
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
  - 97.59
  - 82.41
  - 59.51176317249639
  - 73.91581834840758
input:
  lower:
  - -0.9179601139988796
  upper:
  - 2.7538803419966387
disturbance:
  lower:
  - -73.91581834840758
  upper:
  - 59.51176317249639
patient:
  name: adolescent#002
  gb_mg_dl: 152.41
  basal_u_per_h: 0.9179601139988796
  cr_g_per_u: 5.0
  cf_mg_dl_per_u: 13.1750891807
  tdi_u_per_day: 62.031042736
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.005477216156832186
    p1: 0.9629871906379914
    p2: 0.9629870830728822
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -108.01926186673342
  meal:
    Km: 0.28789894066909283
    q1: 0.9656347649559156
    q2: 0.9656351896176574
    d: 5
    input: g per step
  first_order:
    pe: 0.987662372975996
    ke: -1.3327013643199732
  nrmse:
    insulin_day_fit: 0.058820483749738334
    meal_day_fit: 0.3480589440662911
    validation_day: 0.5761004147890191
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.7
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
        u: 3.036
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 1.8359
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
        u: 8.0
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 12.0
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 10.0
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 10.0
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 15.0
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 13.0
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.459
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 1.8359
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
