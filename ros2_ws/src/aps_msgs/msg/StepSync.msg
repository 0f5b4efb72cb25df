# Lockstep barrier of the emulation (not part of the modeled network): each node publishes one
# StepSync when it has finished a step, so that the emulation can advance deterministically.

builtin_interfaces/Time stamp  # simulated time of the finished step
int64 step                     # 5-min step index the node has finished

string node                    # name of the publishing node
uint64 published_count         # messages this node has published on its main output topic so far
