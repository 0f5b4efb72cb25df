# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adult#008
sample_time_min: 5
A:
- - 0.9902664048847846
  - 0.0
- - 0.0
  - 0.0
B:
- - -1.3127914716704818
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
  - 106.76999999999998
  - 73.23000000000002
  - 28.679996608045396
  - 71.39588001572628
input:
  lower:
  - -1.1414237999981711
  upper:
  - 3.424271399994513
disturbance:
  lower:
  - -71.39588001572628
  upper:
  - 28.679996608045396
patient:
  name: adult#008
  gb_mg_dl: 143.23000000000002
  basal_u_per_h: 1.1414237999981711
  cr_g_per_u: 13.0
  cf_mg_dl_per_u: 12.2505850562
  tdi_u_per_day: 42.7787865846
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.006578379876153158
    p1: 0.8938096284273082
    p2: 0.9785683469843399
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -134.87220868868306
  meal:
    Km: 0.07382573452174543
    q1: 0.9442431394201728
    q2: 0.9833693135091478
    d: 1
    input: g per step
  first_order:
    pe: 0.9902664048847846
    ke: -1.3127914716704818
  nrmse:
    insulin_day_fit: 0.05509471105209735
    meal_day_fit: 0.3107225944199242
    validation_day: 0.3709460554204406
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
        u: 3.2652
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 2.2828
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
        u: 3.0769
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 4.6154
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 3.8462
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 3.8462
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 5.7692
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 5.0
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.5707
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 2.2828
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
