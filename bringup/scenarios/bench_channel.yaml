# Planner benchmark map "channel" (bench/planner.py): a 40 m x 20 m area with a zig-zag river
# channel, 5 m wide, centre line (-2,4)-(10,16)-(20,4)-(30,16)-(42,4); the banks outside it are the
# obstacles. Start (1, 5), final target (39, 5): the straight line crosses both banks, so the path
# has to follow all four bends. Generated once with shapely (channel = buffered centre line,
# banks = area minus channel) and written here as polygons.
description: "Planner bench: 40 m x 20 m zig-zag channel (5 m wide, 4 bends), no floaters, still water"
area: {x_min: 0.0, y_min: 0.0, x_max: 40.0, y_max: 20.0}
home: {latitude_deg: 29.7495, longitude_deg: 107.2625}
reefs:
  - {name: bank_0, polygon: [[40, 0], [0, 0], [0, 2.464], [9.832, 12.296], [20, 0.095], [30.168, 12.296], [40, 2.464]]}
  - {name: bank_1, polygon: [[0, 20], [40, 20], [40, 9.536], [29.832, 19.704], [20, 7.905], [10.168, 19.704], [0, 9.536]]}
boat:
  start: {x: 1.0, y: 5.0, yaw_deg: 45.0}
  max_speed_mps: 0.8
  max_accel_mps2: 0.8
  hull_radius_m: 0.25
  capture_radius_m: 0.35
mission:
  final_target: [39.0, 5.0]
  arrive_radius_m: 0.4
  timeout_s: 600.0
floaters:
  positions: []
flow: []
