# Description of a run, published once with transient-local (latched) durability so that a bag
# recorded from the run carries its configuration.

builtin_interfaces/Time stamp  # simulated time at which the run started
string system_name             # name of the system model
string policy                  # transmission scheduling policy in use
uint32 alpha                   # safe time interval alpha of the maximal RCI set [5-min steps]
uint32 state_dim               # n, length of state vectors
uint32 input_dim               # m, length of input vectors
string config_yaml             # full text of the system (config) YAML file
string scenario_yaml           # full text of the scenario YAML file
int64 seed                     # random seed
int64 steps                    # number of 5-min steps in the run

# Authentication (issue 19): the start signal, signed by the harness with the run's sync key
# (aps_common.auth.run_info_bytes); a node starts only on a RunInfo whose tag verifies.
uint64 sequence                # the harness's CLOCK_MONOTONIC in ns
uint8[] auth_tag               # HMAC-SHA256 with the run's sync key; empty if unauthenticated
