# The paper's 10 m x 10 m world (section 4.4.1, Figures 17-18): start (1, 1), final target (9, 2), 5 floaters,
# 2 moving obstacles at 0.2 m/s; boat max speed 0.7 m/s, acceleration 0.2 m/s^2 (paper 4.4.1).
# reef_c is moved east (it covered the vortex centre (5, 5.5) in the default layout).
# Flow: uniform south->north 0.05 m/s plus two counter-clockwise Lamb-Oseen vortices at (3.5, 4) and
# (5, 5.5). Parameters: velocity_mps [0, 0.05]; each vortex circulation_m2ps 1.0, core_radius_m 0.6
# (max tangential speed 0.17 m/s at r = 0.67 m; 0.08 m/s at r = 2 m).
description: "Paper 4.4.1: uniform 0.05 m/s south->north + two vortices at (3.5, 4) and (5, 5.5); boat 0.7 m/s, 0.2 m/s^2"
area: {x_min: 0.0, y_min: 0.0, x_max: 10.0, y_max: 10.0}
home: {latitude_deg: 29.7495, longitude_deg: 107.2625}
reefs:
  - {name: reef_a, polygon: [[3.0, 0.5], [4.0, 0.5], [4.0, 2.0], [3.0, 2.0]]}
  - {name: reef_b, polygon: [[6.0, 1.3], [7.0, 1.3], [7.0, 2.8], [6.0, 2.8]]}
  - {name: reef_c, polygon: [[6.6, 4.9], [7.8, 4.8], [8.0, 5.9], [6.8, 6.1]]}
  - {name: reef_d, polygon: [[1.2, 6.8], [2.4, 6.8], [2.4, 8.2], [1.2, 8.2]]}
  - {name: reef_e, polygon: [[7.2, 6.8], [8.5, 6.8], [8.5, 8.0], [7.2, 8.0]]}
boat:
  start: {x: 1.0, y: 1.0, yaw_deg: 0.0}
  max_speed_mps: 0.7
  max_accel_mps2: 0.2
  hull_radius_m: 0.25
  capture_radius_m: 0.35
mission:
  final_target: [9.0, 2.0]
  arrive_radius_m: 0.4
  timeout_s: 300.0
floaters:
  positions: [[2.8, 2.6], [4.0, 3.2], [3.2, 5.0], [5.2, 3.0], [9.4, 3.5]]
  random_walk_std: 0.003
obstacles:
  - {radius_m: 0.3, waypoints: [[1.0, 4.2], [9.0, 4.2]], speed_mps: 0.2}
  - {radius_m: 0.3, waypoints: [[9.3, 9.0], [9.3, 3.0]], speed_mps: 0.2}
flow:
  - {type: uniform, velocity_mps: [0.0, 0.05]}
  - {type: vortex, center: [3.5, 4.0], circulation_m2ps: 1.0, core_radius_m: 0.6}
  - {type: vortex, center: [5.0, 5.5], circulation_m2ps: 1.0, core_radius_m: 0.6}
