# Drift predictions of every confirmed track. header.frame_id = "map" (ENU).
uint8 MODE_NONE = 0                # static target: last seen position (the baseline the paper argues against)
uint8 MODE_UNIFORM = 1             # the paper's equation 1: constant Vm and direction alpha from the samples
uint8 MODE_FIELD = 2               # RK4 through the estimated time-varying flow field

uint8 FLOW_NONE = 0                # no flow sample received yet: zero drift, large covariance
uint8 FLOW_ESTIMATED = 1

std_msgs/Header header             # stamp = time of points[0] of each prediction [sim time]
uint8 mode
uint8 flow_state
float64 horizon_s                  # prediction horizon [s]
float64 step_s                     # spacing of the predicted points [s]
DriftPrediction[] predictions
