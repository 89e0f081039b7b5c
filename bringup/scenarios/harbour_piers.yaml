# A 20 m x 12 m harbour basin, not used to tune the planner: a quay block on the south bank, a pier
# from the north bank in the west, a free-standing finger pier in the middle and a pier from the
# south bank in the east, with an eddy in its lee. Seven floaters spread over the basin, placed so
# that each stays clear of the piers long enough to be caught; the current sets slowly west and
# north with a tidal swing. The boat starts in the south-west corner and ends at the north-east
# mooring.
description: "Harbour 20 m x 12 m: quay block, three piers, 7 floaters, westward current with a tidal swing and an eddy"
area: {x_min: 0.0, y_min: 0.0, x_max: 20.0, y_max: 12.0}
home: {latitude_deg: 29.7495, longitude_deg: 107.2625}
reefs:
  - {name: quay_south, polygon: [[8.0, 0.0], [12.0, 0.0], [12.0, 1.5], [8.0, 1.5]]}
  - {name: pier_northwest, polygon: [[4.0, 7.5], [4.8, 7.5], [4.8, 12.0], [4.0, 12.0]]}
  - {name: finger_pier, polygon: [[10.5, 4.5], [11.3, 4.5], [11.3, 9.5], [10.5, 9.5]]}
  - {name: pier_east, polygon: [[15.0, 0.0], [15.8, 0.0], [15.8, 5.5], [15.0, 5.5]]}
boat:
  start: {x: 1.5, y: 1.5, yaw_deg: 30.0}
  max_speed_mps: 0.8
  max_accel_mps2: 0.8
  hull_radius_m: 0.25
  capture_radius_m: 0.35
mission:
  final_target: [18.5, 10.5]
  arrive_radius_m: 0.4
  timeout_s: 400.0
floaters:
  positions: [[2.5, 4.0], [7.0, 3.0], [8.0, 9.0], [9.0, 6.0], [13.0, 3.0], [16.0, 9.0], [18.0, 6.5]]
  random_walk_std: 0.003
flow:
  - {type: uniform, velocity_mps: [-0.03, 0.015]}
  - {type: periodic, amplitude_mps: [0.02, 0.0], period_s: 60.0, phase_rad: 0.0}
  - {type: vortex, center: [17.5, 3.0], circulation_m2ps: 0.5, core_radius_m: 1.0}
