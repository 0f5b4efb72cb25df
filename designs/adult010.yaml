# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adult#010
sample_time_min: 5
A:
- - 0.9874121546375563
  - 0.0
- - 0.0
  - 0.0
B:
- - -1.0542877595035747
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
  - 97.16999999999999
  - 82.83000000000001
  - 56.01104756879107
  - 82.76807492151401
input:
  lower:
  - -1.0186894440032292
  upper:
  - 3.056068332009688
disturbance:
  lower:
  - -82.76807492151401
  upper:
  - 56.01104756879107
patient:
  name: adult#010
  gb_mg_dl: 152.83
  basal_u_per_h: 1.0186894440032292
  cr_g_per_u: 5.0
  cf_mg_dl_per_u: 10.69260456
  tdi_u_per_day: 64.448546656
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.004510510796318871
    p1: 0.9622365775095455
    p2: 0.9622364071139744
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -83.75442572952784
  meal:
    Km: 0.1911343899770446
    q1: 0.9661717387251149
    q2: 0.9661722733601427
    d: 5
    input: g per step
  first_order:
    pe: 0.9874121546375563
    ke: -1.0542877595035747
  nrmse:
    insulin_day_fit: 0.10346641028545851
    meal_day_fit: 0.20557247453897612
    validation_day: 0.28373382444480966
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
        u: 3.7409
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 2.0374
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
        u_per_h: 0.5093
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 2.0374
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
