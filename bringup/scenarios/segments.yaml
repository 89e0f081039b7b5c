# The paper's segment-based fixed-point cleaning (section 4.4.2, Figure 19) in the 10 m x 10 m world
# of section 4.1 (the reefs and moving obstacles of uniform_0p10.yaml): the first segment goes from
# the start (1, 1) to (9, 2); the second from there (the paper's (8.9, 1.5)) to (9, 9), with a UAV
# re-survey when it starts (the planner calls /uav/survey). Floaters are spread over the area, three
# of them only in the northern half. Flow: uniform south->north 0.05 m/s (velocity_mps [0, 0.05]).
# Floater x positions avoid the columns north of them that hold a reef, so the drift does not strand
# them before the boat gets there.
description: "Paper 4.4.2 (Fig. 19): segment-based cleaning, (1,1)->(9,2) then re-survey and ->(9,9), uniform 0.05 m/s"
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
  final_target: [9.0, 9.0]
  arrive_radius_m: 0.4
  timeout_s: 400.0
  segments:
    - {final_target: [9.0, 2.0]}
    - {final_target: [9.0, 9.0], resurvey: true}
floaters:
  # southern half: [3.6, 2.8], [6.6, 3.4], [2.9, 4.2]; northern half: [3.5, 5.6], [6.8, 5.2], [8.9, 5.8]
  positions: [[3.6, 2.8], [6.6, 3.4], [2.9, 4.2], [3.5, 5.6], [6.8, 5.2], [8.9, 5.8]]
  random_walk_std: 0.003
obstacles:
  - {radius_m: 0.3, waypoints: [[1.0, 4.2], [9.0, 4.2]], speed_mps: 0.2}
  - {radius_m: 0.3, waypoints: [[9.3, 9.0], [9.3, 3.0]], speed_mps: 0.2}
flow:
  - {type: uniform, velocity_mps: [0.0, 0.05]}
