# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adolescent#010
sample_time_min: 5
A:
- - 0.9866461117630393
  - 0.0
- - 0.0
  - 0.0
B:
- - -4.372644934288058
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
  - 105.13
  - 74.87
  - 37.2743282496656
  - 72.28876985357657
input:
  lower:
  - -0.7869913920021036
  upper:
  - 2.3609741760063105
disturbance:
  lower:
  - -72.28876985357657
  upper:
  - 37.2743282496656
patient:
  name: adolescent#010
  gb_mg_dl: 144.87
  basal_u_per_h: 0.7869913920021036
  cr_g_per_u: 14.0
  cf_mg_dl_per_u: 31.8684843717
  tdi_u_per_day: 33.1735076937
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.021053458658571365
    p1: 0.9599383806571871
    p2: 0.9599383126050448
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -327.44357723359633
  meal:
    Km: 0.22843254876026947
    q1: 0.969712996230854
    q2: 0.9697130280361012
    d: 8
    input: g per step
  first_order:
    pe: 0.9866461117630393
    ke: -4.372644934288058
  nrmse:
    insulin_day_fit: 0.12432970908591356
    meal_day_fit: 0.6312590844658719
    validation_day: 1.2839221541768444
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
        u: 1.2552
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 1.574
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
        u: 2.8571
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 4.2857
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 3.5714
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 3.5714
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 5.3571
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 4.6429
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.3935
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 1.574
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
