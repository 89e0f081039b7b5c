"""The planner's lockstep latency default, in a module of its own: the orchestrator reads it for
every run (it passes the value on and states it in summary.json), and importing the planner for
one number would cost each run the planner's imports (scipy, shapely) a second time."""

PLANNING_LATENCY_S = 0.3
"""lockstep: a plan lands (is published) this long after its request in sim time [s]."""
