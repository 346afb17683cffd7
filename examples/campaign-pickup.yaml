# Payload pickups on every shipped airframe: a waypoint loop with yaw motion scaled to the
# vehicle (lengths in arm lengths), a payload of +10 to +60 % of the vehicle's mass picked
# up at a random time, its centre within 12 % of the arm length of the vehicle's (|x, y| <=
# 0.12 arm; below it by up to 0.12 arm), the examples' gyro noise; the controller told the
# vehicle as it was before the pickup. tools/reproduce/pickup.py flies it for ICL, MRAC and
# the geometric baseline (the same draws for each) and measures each run from the pickup on.
#   sitl-plant campaign examples/campaign-pickup.yaml -o pickup.csv
#   python tools/reproduce/pickup.py --campaign examples/campaign-pickup.yaml
scenario:
  airframe: seed000-quad
  controller: {type: icl}
  lengths_in_arms: true
  trajectory: {type: waypoints, segment_s: 4.0, repeat: 3, yaw_amplitude_deg: 15,
               yaw_period_s: 6.0,
               points: [[0, 0, -9], [4, -4, -9], [0, 4, -9], [-4, -4, -9], [0, 0, -9]]}
  sensors: {gyro_noise_std: 0.005}
  events:
    - {t: 10, payload: {mass_fraction: 0.3, offset: [0.0, 0.0, 0.0]}}
  duration_s: 36
  metrics_from_s: 31            # at least 15 s after the latest pickup
runs: 1000
seed: 25
vary:
  airframe: {grid: [crazyflie, generic-quad-x, seed000-quad, seed003-quad, heavy-quad-25kg]}
  events.0.t: {uniform: [6.0, 16.0]}
  events.0.payload.mass_fraction: {uniform: [0.1, 0.6]}
  events.0.payload.offset.0: {uniform: [-0.085, 0.085]}   # arm lengths, forward
  events.0.payload.offset.1: {uniform: [-0.085, 0.085]}   # arm lengths, right
  events.0.payload.offset.2: {uniform: [0.0, 0.12]}       # arm lengths, down
