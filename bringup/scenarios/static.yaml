# The paper's 10 m x 10 m world of section 4.1 (the layout of uniform_0p10.yaml): start (1, 1),
# final target (9, 2), reefs, 5 floaters, 2 moving obstacles at 0.2 m/s.
# Flow: none (still water). Parameters: no flow terms.
description: "Still water (no current): 10 m x 10 m, 5 floaters, 2 moving obstacles"
area: {x_min: 0.0, y_min: 0.0, x_max: 10.0, y_max: 10.0}
home: {latitude_deg: 29.7495, longitude_deg: 107.2625}
reefs:
  - {name: reef_a, polygon: [[3.0, 0.5], [4.0, 0.5], [4.0, 2.0], [3.0, 2.0]]}
  - {name: reef_b, polygon: [[6.0, 1.3], [7.0, 1.3], [7.0, 2.8], [6.0, 2.8]]}
  - {name: reef_c, polygon: [[4.5, 5.0], [6.0, 4.8], [6.3, 6.2], [4.8, 6.5]]}
  - {name: reef_d, polygon: [[1.2, 6.8], [2.4, 6.8], [2.4, 8.2], [1.2, 8.2]]}
  - {name: reef_e, polygon: [[7.2, 6.8], [8.5, 6.8], [8.5, 8.0], [7.2, 8.0]]}
boat:
  start: {x: 1.0, y: 1.0, yaw_deg: 0.0}
  max_speed_mps: 0.8
  max_accel_mps2: 0.8
  hull_radius_m: 0.25
  capture_radius_m: 0.35
mission:
  final_target: [9.0, 2.0]
  arrive_radius_m: 0.4
  timeout_s: 300.0
floaters:
  positions: [[2.8, 2.6], [4.0, 3.2], [3.2, 5.0], [6.7, 3.4], [8.9, 4.0]]
  random_walk_std: 0.003
obstacles:
  - {radius_m: 0.3, waypoints: [[1.0, 4.2], [9.0, 4.2]], speed_mps: 0.2}
  - {radius_m: 0.3, waypoints: [[9.3, 9.0], [9.3, 3.0]], speed_mps: 0.2}
flow: []
