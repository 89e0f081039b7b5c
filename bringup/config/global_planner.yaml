# ROS parameters of the global_planner node (python -m global_planner.node).
# The orchestrator adds use_sim_time, variant, seed, final_targets_xy, arrive_radius_m,
# hull_radius_m, capture_radius_m and boat_speed_mps. Every other parameter defaults to its settings
# dataclass (global_planner.node.PlannerNodeSettings, global_planner.rrt.RrtSettings,
# global_planner.ordering.OrderSettings), whose defaults are the tuned values; this file lists only
# what the node runs with differently. Floats must be written with a decimal point (ROS parameter types).
global_planner:
  ros__parameters:
    replan_intercept_shift_m: 1.0   # PlannerNodeSettings: 0.5
