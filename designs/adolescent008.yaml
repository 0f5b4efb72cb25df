# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adolescent#008
sample_time_min: 5
A:
- - 0.9845288461765814
  - 0.0
- - 0.0
  - 0.0
B:
- - -1.1273930914682946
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
  - 105.69999999999999
  - 74.30000000000001
  - 104.00320168682899
  - 65.27349167244918
input:
  lower:
  - -0.557779060799173
  upper:
  - 1.6733371823975192
disturbance:
  lower:
  - -65.27349167244918
  upper:
  - 104.00320168682899
patient:
  name: adolescent#008
  gb_mg_dl: 144.3
  basal_u_per_h: 0.557779060799173
  cr_g_per_u: 4.0
  cf_mg_dl_per_u: 11.9355179763
  tdi_u_per_day: 63.3866974592
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.007285922405006448
    p1: 0.953586966897102
    p2: 0.9535863243431003
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -72.87065362647795
  meal:
    Km: 0.432826716406061
    q1: 0.9481965552585654
    q2: 0.9624106988308051
    d: 6
    input: g per step
  first_order:
    pe: 0.9845288461765814
    ke: -1.1273930914682946
  nrmse:
    insulin_day_fit: 0.13901259669221033
    meal_day_fit: 0.18498366354157572
    validation_day: 0.2387345207625922
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.9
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
        u: 3.3513
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 1.1156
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
        u: 10.0
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 15.0
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 12.5
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 12.5
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 18.75
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 16.25
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.2789
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 1.1156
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
