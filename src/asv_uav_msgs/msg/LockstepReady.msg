# A lockstep node's answer to a barrier (or its registration). See asv_common.lockstep.
# Published by every lockstep node on /lockstep/ready (reliable, transient local).

string node                        # fully qualified node name
bool registering                   # true: the node just started (not the answer to a barrier)
uint64 barrier                     # the barrier handled (LockstepTick.barrier)
builtin_interfaces/Time done       # its sim time
bool has_next_due
builtin_interfaces/Time next_due   # earliest sim time at which the node has work of its own again
string[] wake_topics               # a new message announced on one of these makes the node due
# Messages published by this node so far: publication sequence number of the last one per topic.
string[] topics
uint64[] counts
