# ICL against a wrong belief: the controller is told a mass off the truth (normal, 15 %
# standard deviation) and an inertia off it by up to 20 % per axis (uniform; ranges kept
# inside the triangle inequalities, J_xx + J_yy >= J_zz, which a sampled belief must obey),
# with gyro noise; how close the estimates end and how well it tracks once learnt.
#   sitl-plant campaign examples/campaign-belief.yaml -o belief.csv --plot belief-plots
scenario:
  airframe: seed000-quad
  controller: {type: icl, belief: {mass: 1.16, inertia: [0.013, 0.013, 0.024]}}
  trajectory: {type: figure8, center: [0, 0, -1.5], size: [1.2, 0.6], period_s: 8,
               yaw_amplitude_deg: 30, yaw_period_s: 4}
  sensors: {gyro_noise_std: 0.005}
  duration_s: 30
  metrics_from_s: 15
runs: 60
seed: 2
vary:
  controller.belief.mass: {normal: [1.16, 0.174]}
  controller.belief.inertia.0: {uniform: [0.0125, 0.0156]}
  controller.belief.inertia.1: {uniform: [0.0125, 0.0156]}
  controller.belief.inertia.2: {uniform: [0.0192, 0.0245]}
