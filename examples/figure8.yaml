# The foundation example: seed 000's quadrotor flies a figure-eight with the geometric controller,
# told a mass of 1.0 kg while the truth is 1.16 kg; a 0.2 kg payload is attached at t = 10 s.
airframe: seed000-quad          # a shipped airframe name, or a mapping {base: NAME, mass: .., inertia: [..], ...} overriding its fields
controller:
  type: geometric               # later: icl, mrac, backstepping
  belief: {mass: 1.0}           # what the controller is told; unspecified fields = the truth
trajectory:
  type: figure8                 # hover | circle | figure8 | waypoints
  center: [0, 0, -1.5]          # NED, m
  size: [1.2, 0.6]              # m
  period_s: 8
sensors: {gyro_noise_std: 0.0}
events:
  - {t: 10, payload: {mass: 0.2}}
duration_s: 20
physics_rate_hz: 1000
control_rate_hz: 250
seed: 1
