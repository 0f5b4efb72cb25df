# Lockstep barrier of the emulation (not part of the modeled network): each node publishes one
# StepSync when it has finished a step. A downstream node waits for its upstream's StepSync and
# for as many messages on each link as the upstream announces, so lockstep runs are
# deterministic and a message dropped by fault injection (never published) cannot deadlock.

builtin_interfaces/Time stamp  # simulated time of the finished step
int64 step                     # 5-min step index the node has finished

string node                    # name of the publishing node
string[] topics                # output topics of this node
uint64[] published_counts      # messages published on each of `topics` so far (same order)

# Authentication (issue 19): a forged StepSync would end a run early, falsify its summary or
# release a lockstep barrier. Signed with the run's sync key (aps_common.auth.sync_bytes);
# receivers accept a node's syncs only with increasing sequence numbers (no replay).
uint64 sequence                # the publisher's CLOCK_MONOTONIC in ns, strictly increasing
uint8[] auth_tag               # HMAC-SHA256 with the run's sync key; empty if unauthenticated
