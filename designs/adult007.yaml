# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adult#007
sample_time_min: 5
A:
- - 0.9853178941376847
  - 0.0
- - 0.0
  - 0.0
B:
- - -3.6162806818633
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
  - 114.74000000000001
  - 65.25999999999999
  - 37.29374997304175
  - 61.457505899373714
input:
  lower:
  - -1.3714874299980062
  upper:
  - 4.114462289994019
disturbance:
  lower:
  - -61.457505899373714
  upper:
  - 37.29374997304175
patient:
  name: adult#007
  gb_mg_dl: 135.26
  basal_u_per_h: 1.3714874299980062
  cr_g_per_u: 22.0
  cf_mg_dl_per_u: 26.1530845971
  tdi_u_per_day: 42.0066074109
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.02104760078679522
    p1: 0.9559536204631468
    p2: 0.9559537133879422
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -246.3053131325823
  meal:
    Km: 0.16820261333352599
    q1: 0.9612468972404484
    q2: 0.9612467697859574
    d: 6
    input: g per step
  first_order:
    pe: 0.9853178941376847
    ke: -3.6162806818633
  nrmse:
    insulin_day_fit: 0.28999459408999495
    meal_day_fit: 0.21546284046971512
    validation_day: 0.22846542300894998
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
        u: 1.5295
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 2.743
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
        u_per_h: 0.6857
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 2.743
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
