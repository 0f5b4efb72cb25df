# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: child#005
sample_time_min: 5
A:
- - 0.9830951856067884
  - 0.0
- - 0.0
  - 0.0
B:
- - -7.555998298850781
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
  - 112.12970809995215
  - 67.87029190004785
  - 10.191741119917321
  - 98.87029190004785
input:
  lower:
  - -0.5151293243238318
  upper:
  - 1.5453879729714957
disturbance:
  lower:
  - -98.87029190004785
  upper:
  - 10.191741119917321
patient:
  name: child#005
  gb_mg_dl: 137.87029190004785
  basal_u_per_h: 0.5151293243238318
  cr_g_per_u: 7.0
  cf_mg_dl_per_u: 33.6312561084
  tdi_u_per_day: 40.9345323552
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.0583010570810662
    p1: 0.9492852734206865
    p2: 0.9492856985190172
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -446.9731594264075
  meal:
    Km: 0.8774761539616774
    q1: 0.9639219002374069
    q2: 0.9639213779225648
    d: 8
    input: g per step
  first_order:
    pe: 0.9830951856067884
    ke: -7.555998298850781
  nrmse:
    insulin_day_fit: 0.302801344495368
    meal_day_fit: 1.6011166409201079
    validation_day: 1.6046686789228424
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.99
  alpha: 6
  alpha_cap: 6
  facets: 6
  vertices: 6
  status: ok-below-basal
  state: 'z = (e, r): e insulin effect of temp basal, r = CGM - Gb - e'
experiments:
  insulin:
    description: 'insulin: bolus 40/CF at 1 h, 2x basal 9-11 h, suspend 16-18 h'
    events:
    - bolus:
        step: 12
        u: 1.1894
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 1.0303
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
        u: 5.7143
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 8.5714
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 7.1429
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 7.1429
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 10.7143
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 9.2857
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.2576
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 1.0303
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
