# aps-cohort's default run as a study file: the paper's controller on all 30 simglucose
# patients for one day (scenarios/patient_day.yaml, seed 1, unannounced meals), periodic vs
# self-triggered vs loss-tolerant, in-process (aps_study.cohort.run_one): 90 patient-days.
# `make studies` runs it and writes the tables of docs/virtual_patients.md from the dataset:
#   aps-study run studies/cohort_day.yaml --out results/studies/cohort_day
#   aps-study report results/studies/cohort_day --into docs/virtual_patients.md
name: cohort_day
model: patient
system: ../offline/configs/paper.yaml
scenario: ../scenarios/patient_day.yaml
patients: all
policies: [periodic, self-triggered, loss-tolerant]
days: 1
seeds: [-1]
baseline: periodic
traces: false
