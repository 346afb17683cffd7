# ICL payload robustness: seed 000's quadrotor flying a figure-eight with yaw motion takes a
# payload at t = 10 s, its mass swept (grid) and its centre off the vehicle's by a random
# offset; the mass error and the tracking after it, over the payload's mass and offset.
#   sitl-plant campaign examples/campaign-payload.yaml -o payload.csv --plot payload-plots
scenario:
  airframe: seed000-quad
  controller: {type: icl}
  trajectory: {type: figure8, center: [0, 0, -1.5], size: [1.2, 0.6], period_s: 8,
               yaw_amplitude_deg: 30, yaw_period_s: 4}
  sensors: {gyro_noise_std: 0.005}
  events:
    - {t: 10, payload: {mass: 0.3, offset: [0.0, 0.0, 0.0]}}
  duration_s: 30
  metrics_from_s: 20            # tracking 10-20 s after the payload
runs: 60
seed: 1
vary:
  events.0.payload.mass: {grid: [0.12, 0.35, 0.58]}      # +10, +30, +50 % of 1.16 kg
  events.0.payload.offset.0: {uniform: [-0.03, 0.03]}     # m, forward
  events.0.payload.offset.1: {uniform: [-0.03, 0.03]}     # m, right
