# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adult#006
sample_time_min: 5
A:
- - 0.9891630112598804
  - 0.0
- - 0.0
  - 0.0
B:
- - -1.8759545760415448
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
  - 114.36000000000001
  - 65.63999999999999
  - 64.15666508349734
  - 67.0726167718185
input:
  lower:
  - -1.7245337199981496
  upper:
  - 5.173601159994449
disturbance:
  lower:
  - -67.0726167718185
  upper:
  - 64.15666508349734
patient:
  name: adult#006
  gb_mg_dl: 135.64
  basal_u_per_h: 1.7245337199981496
  cr_g_per_u: 10.0
  cf_mg_dl_per_u: 18.21328135
  tdi_u_per_day: 61.38880928
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.005948443305288839
    p1: 0.9674891049368024
    p2: 0.9674889982009439
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -173.1066277753498
  meal:
    Km: 0.16875502975875803
    q1: 0.9641179646868799
    q2: 0.9765127245063706
    d: 7
    input: g per step
  first_order:
    pe: 0.9891630112598804
    ke: -1.8759545760415448
  nrmse:
    insulin_day_fit: 0.0686406831335106
    meal_day_fit: 0.10226043286999528
    validation_day: 0.14355403209189094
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
        u: 2.1962
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 3.4491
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
        u_per_h: 0.8623
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 3.4491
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
