# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adolescent#005
sample_time_min: 5
A:
- - 0.9855711658699701
  - 0.0
- - 0.0
  - 0.0
B:
- - -2.4994840712657713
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
  - 110.96999999999997
  - 69.03000000000003
  - 101.79915372667821
  - 65.02811798861713
input:
  lower:
  - -0.722418920001606
  upper:
  - 2.1672567600048183
disturbance:
  lower:
  - -65.02811798861713
  upper:
  - 101.79915372667821
patient:
  name: adolescent#005
  gb_mg_dl: 139.03000000000003
  basal_u_per_h: 0.722418920001606
  cr_g_per_u: 12.0
  cf_mg_dl_per_u: 20.9084301999
  tdi_u_per_day: 34.0047207467
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.014050009548831007
    p1: 0.9567134179547825
    p2: 0.9567135374373641
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -173.228415320385
  meal:
    Km: 0.40381754454732277
    q1: 0.9350417622307455
    q2: 0.9654683471772402
    d: 6
    input: g per step
  first_order:
    pe: 0.9855711658699701
    ke: -2.4994840712657713
  nrmse:
    insulin_day_fit: 0.12030286284293193
    meal_day_fit: 0.0901441416507034
    validation_day: 0.12053706764868967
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
        u: 1.9131
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 1.4448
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
        u: 3.3333
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 5.0
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 4.1667
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 4.1667
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 6.25
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 5.4167
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.3612
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 1.4448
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
