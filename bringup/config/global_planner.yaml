# ROS parameters of the global_planner node (python -m global_planner.node): overrides only.
# The tuned values are the defaults of the settings dataclasses (global_planner.replan.PlannerNodeSettings,
# global_planner.rrt.RrtSettings, global_planner.ordering.OrderSettings).
# The orchestrator adds use_sim_time, variant, seed, final_targets_xy, arrive_radius_m,
# hull_radius_m, capture_radius_m and boat_speed_mps.
# Floats must be written with a decimal point (ROS parameter types).
/**/global_planner:   # any namespace (run_all.py --namespace)
  ros__parameters:
    # RRT* (RrtSettings); variant rrt_star|improved sets the four use_* switches
    step_size_m: 0.5
    max_iterations: 50000           # paper, Table 5
    goal_bias: 0.05
    goal_tolerance_m: 0.5
    rewire_gamma_m: 0.0             # 0: from the free area
    rewire_radius_max_m: 1.5
    refine_iterations: 60            # replanning runs while the boat moves: keep a plan well under a second
    time_budget_s: 0.4              # wall-time budget per leg (0: none); a leg that finds nothing in it falls back to the visibility graph
    delta_s_m: 0.5                  # band offset step (eq. 2)
    band_extra_steps: 3
    band_sample_fraction: 1.0
    band_patience_iterations: 200
    band_growth: 1.5
    zeta: 1.0                       # eq. 3
    eta: 1.0                        # eq. 4
    rho0_m: 1.5                     # eq. 4, from the raw reef
    apf_weight: 1.0
    key_node_radius_m: 0.8
    # cleaning order (OrderSettings)
    exact_max_targets: 8
    improve_passes: 4
    keep_radius_m: 1.0              # the target the boat heads for keeps its meeting place while the floater passes within this
    spare_time_s: 5.0               # an intercept counts only when the floater is still in reach 5 s later
