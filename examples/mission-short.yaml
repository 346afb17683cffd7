# A short waypoint mission around home: `mission plan examples/mission-short.yaml`,
# `mission preview examples/mission-short.yaml -o preview.png`, and on the SITL plant
# `mission fly examples/mission-short.yaml --sim`. Waypoints in local NED from home (m);
# headings in degrees; the vehicle stops and holds where hold_s is given.
v_max: 1.5            # m/s
a_max: 2.0            # m/s^2
planner: minsnap      # minsnap | minjerk | spline43
waypoints:
  - {ned: [0, 0, -2]}
  - {ned: [2, 0, -2], yaw_deg: 0}
  - {ned: [2, 2, -2.5], yaw_deg: 90, hold_s: 1.0}
  - {ned: [0, 2, -2]}
  - {ned: [0, 0, -2], yaw_deg: 0}
