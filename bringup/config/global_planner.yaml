# ROS parameters of the global_planner node (python -m global_planner.node).
# The orchestrator adds use_sim_time, variant, seed, final_targets_xy, arrive_radius_m,
# hull_radius_m, capture_radius_m and boat_speed_mps. Every other parameter defaults to its settings dataclass
# (global_planner.rrt.RrtSettings, global_planner.ordering.OrderSettings,
# global_planner.node.PlannerNodeSettings); the values below are those defaults, listed to be tuned.
# Floats must be written with a decimal point (ROS parameter types).
global_planner:
  ros__parameters:
    # node (PlannerNodeSettings)
    safety_margin_m: 0.5            # hull 0.25 + 0.5 = the paper's safety distance 0.75 m
    catch_margin_m: 0.3             # hull clearance while homing (the DWA's homing clearance): intercepts within
                                    # capture radius + (0.5 - 0.3) m of the free space count as reachable
    cruise_speed_fraction: 0.75     # intercepts are timed at this fraction of boat_speed_mps
    sprint: true                    # a plan that skips a target is tried again with intercepts at boat_speed_mps
    rate_hz: 4.0
    replan_intercept_shift_m: 1.0
    replan_path_deviation_m: 1.0
    replan_min_interval_s: 2.0
    retry_skipped_s: 5.0            # a plan that skipped a confirmed target is re-planned this often
    odom_max_age_s: 2.0
    predictions_max_age_s: 10.0
    allow_start_escape: true
    start_lead_max_s: 3.0           # plans start where the boat will be when they land (last planning time, capped)
    turn_rate_radps: 1.0            # the DWA's max_yaw_rate_radps: an escape is the quickest one, turn included
    request_resurvey: true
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
