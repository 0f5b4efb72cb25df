# Written by aps-design identify (do not edit): the robust system of one patient
# in aps-offline's schema, plus what the controller and the study need.
name: child#010
sample_time_min: 5
A:
- - 0.9830819649914536
  - 0.0
- - 0.0
  - 0.0
B:
- - -5.621588945221268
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
  - 113.58482260006562
  - 66.41517739993438
  - 102.60454542375169
  - 65.01249239705464
input:
  lower:
  - -0.3975243907343195
  upper:
  - 1.1925731722029584
disturbance:
  lower:
  - -65.01249239705464
  upper:
  - 102.60454542375169
patient:
  name: child#010
  gb_mg_dl: 136.41517739993438
  basal_u_per_h: 0.3975243907343195
  cr_g_per_u: 18.0
  cf_mg_dl_per_u: 29.222745246
  tdi_u_per_day: 20.6516964887
  pump: Insulet
  max_basal_multiple: 4.0
identified:
  insulin:
    K: -0.043443288193115305
    p1: 0.9492460264520929
    p2: 0.9492458292352391
    input: U/h above basal
    steady_state_gain_mg_dl_per_u_per_h: -332.2837990571271
  meal:
    Km: 0.6507394948133847
    q1: 0.9183534783702867
    q2: 0.9621988889243249
    d: 5
    input: g per step
  first_order:
    pe: 0.9830819649914536
    ke: -5.621588945221268
  nrmse:
    insulin_day_fit: 0.3122451318985665
    meal_day_fit: 0.09631500032403485
    validation_day: 0.13637774996270813
design:
  band_mg_dl:
  - 70.0
  - 250.0
  coverage: 0.8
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
        u: 1.3688
    - temp_basal:
        step: 108
        steps: 24
        u_per_h: 0.795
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
        u: 2.2222
    - meal:
        step: 96
        g: 60.0
    - bolus:
        step: 96
        u: 3.3333
    - meal:
        step: 180
        g: 50.0
    - bolus:
        step: 180
        u: 2.7778
  validation:
    description: 'validation: 50/75/65 g at 7:30/12:30/19:00 with bolus, 0.5x basal 15-17 h, 2x basal
      22-23 h'
    events:
    - meal:
        step: 90
        g: 50.0
    - bolus:
        step: 90
        u: 2.7778
    - meal:
        step: 150
        g: 75.0
    - bolus:
        step: 150
        u: 4.1667
    - meal:
        step: 228
        g: 65.0
    - bolus:
        step: 228
        u: 3.6111
    - temp_basal:
        step: 180
        steps: 24
        u_per_h: 0.1988
    - temp_basal:
        step: 264
        steps: 12
        u_per_h: 0.795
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
