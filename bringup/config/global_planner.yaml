# ROS parameters of the global_planner node (python -m global_planner.node): overrides only.
# The tuned values are the defaults of the settings dataclasses (global_planner.replan.PlannerNodeSettings,
# global_planner.rrt.RrtSettings, global_planner.ordering.OrderSettings,
# global_planner.traffic.TrafficSettings as traffic.*).
# The orchestrator adds use_sim_time, variant, seed, final_targets_xy, arrive_radius_m,
# hull_radius_m, capture_radius_m and boat_speed_mps (and with --lockstep: lockstep, planning_latency_s).
# Floats must be written with a decimal point (ROS parameter types).
/**/global_planner:   # any namespace (run_all.py --namespace)
  ros__parameters: {}
