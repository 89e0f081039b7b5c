# Lockstep time (run_all.py --lockstep): the simulator stopped at a barrier and waits for the nodes
# in `due` to answer with a LockstepReady. See asv_common.lockstep for the protocol.
# Published by sim_node on /lockstep/tick/<node> to each due node (reliable, transient local),
# and on /lockstep/stalled while a barrier waits (due = the nodes it still waits for).

builtin_interfaces/Time stamp      # sim time of the barrier
uint64 barrier                     # running number of the barrier (0 = the first)
string[] due                       # fully qualified names of the nodes that must handle this barrier
# What has been published so far by every lockstep node and by the simulator (its messages of this
# barrier included): a node handling the barrier first takes, on each topic it subscribes to, every
# message up to publication sequence number counts[i] of topics[i], and no later one.
string[] topics
uint64[] counts
