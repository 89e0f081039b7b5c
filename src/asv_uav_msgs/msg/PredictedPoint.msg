# One predicted position of a floater.
builtin_interfaces/Time stamp      # time the prediction refers to [sim time]
geometry_msgs/Point position       # predicted position, map ENU [m]; z = 0
float64[4] covariance              # row-major 2x2 covariance of (x, y) [m^2]
