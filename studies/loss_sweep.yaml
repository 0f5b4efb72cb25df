# Message loss as a sweep (issue 11): 0-40 % loss on each of the three modeled links
# (CGM -> controller, controller -> pump, controller -> CGM) on the paper's linear model, one
# day, periodic vs self-triggered vs loss-tolerant, three seeds (the seed decides the meals'
# noise and which messages are dropped). Each task is one run of the ROS 2 node graph in
# lockstep through the harness (graph: true): 6 x 3 x 3 = 54 graph runs. Run and report:
#   aps-study run studies/loss_sweep.yaml --out results/studies/loss_sweep
#   aps-study report results/studies/loss_sweep
name: loss_sweep
model: linear
graph: true
system: ../offline/configs/paper.yaml
scenario: ../scenarios/paper_day.yaml
policies: [periodic, self-triggered, loss-tolerant]
days: 1
seeds: [1, 2, 3]
loss: [0, 0.05, 0.1, 0.2, 0.3, 0.4]
baseline: periodic
traces: false
