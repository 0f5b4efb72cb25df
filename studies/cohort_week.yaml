# The virtual-patient study (issue 11): the paper's controller on all 30 simglucose patients
# for seven days, periodic vs self-triggered vs loss-tolerant, in-process (the node logic
# without ROS, aps_study.cohort.run_one), simglucose's random meals and GuardianRT noise from
# the seed: 30 x 3 x 7 = 630 patient-days. Run and report:
#   aps-study run studies/cohort_week.yaml --out results/studies/cohort_week
#   aps-study report results/studies/cohort_week
name: cohort_week
model: patient
system: ../offline/configs/paper.yaml
scenario: ../scenarios/patient_week.yaml
patients: all
policies: [periodic, self-triggered, loss-tolerant]
days: 7
seeds: [1]
options:
  estimator: kalman
baseline: periodic
traces: true
