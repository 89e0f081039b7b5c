# Estimated surface-current field on a regular grid. header.frame_id = "map" (ENU).
# Cell (i, j) (column i along x, row j along y) is centred at
# (origin_x + (i + 0.5) * resolution_m, origin_y + (j + 0.5) * resolution_m); arrays are row-major (j * width + i).
uint8 STATE_NO_ESTIMATE = 0        # no flow sample yet: arrays are empty, nothing is invented
uint8 STATE_ESTIMATED = 1

std_msgs/Header header             # stamp = time the field refers to [sim time]
uint8 state
float64 origin_x                   # [m]
float64 origin_y                   # [m]
float64 resolution_m               # cell size [m]
uint32 width                       # cells along x
uint32 height                      # cells along y
float32[] u_mean                   # east component [m/s]
float32[] v_mean                   # north component [m/s]
float32[] u_std                    # 1-sigma of u [m/s]
float32[] v_std                    # 1-sigma of v [m/s]
uint32 sample_count                # samples behind the estimate
string model                       # e.g. "gp(rbf)+trend+period=30.0s"
