# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: adolescent#009
sample_time_min: 5
A:
- - 0.9854316069601745
  - 0.0
- - 0.0
  - 0.0
B:
- - -2.4779981059602085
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
  - 112.03
  - 67.97
  - 71.02209480367722
  - 65.76991630178362
input:
  lower:
  - -0.606431551998871
  upper:
  - 1.819294655996613
disturbance:
  lower:
  - -65.76991630178362
  upper:
  - 71.02209480367722
patient:
  name: adolescent#009
  gb_mg_dl: 137.97
  basal_u_per_h: 0.606431551998871
  cr_g_per_u: 21.0
  cf_mg_dl_per_u: 20.013934775
  tdi_u_per_day: 24.0781667718
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.014199989843355068
    p1: 0.9562948374553654
    p2: 0.9562948125930979
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -170.09412769041353
  meal:
    Km: 0.25454826150078425
    q1: 0.947263441731724
    q2: 0.9472633406220244
    d: 6
    input: g per step
  first_order:
    pe: 0.9854316069601745
    ke: -2.4779981059602085
  nrmse:
    insulin_day_fit: 0.12377460072268565
    meal_day_fit: 0.1952036670483037
    validation_day: 0.22049028312192417
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.95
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
        u: 1.9986
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 1.2129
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
        u: 1.9048
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 2.8571
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 2.381
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 2.381
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 3.5714
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 3.0952
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.3032
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 1.2129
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
