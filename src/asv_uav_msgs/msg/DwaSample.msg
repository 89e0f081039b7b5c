# One scored (v, w) sample of a DWA cycle.
float64 v_mps                      # commanded surge speed through the water [m/s]
float64 w_radps                    # commanded yaw rate, CCW positive [rad/s]
bool valid                         # false when the rollout collides
float64 total                      # weighted total cost (lower is better); +inf when invalid
float64[] critic_costs             # unweighted cost per critic, same order as DwaEvaluation.critic_names
