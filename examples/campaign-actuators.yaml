# Actuator-model robustness: every shipped airframe, its motors 2x slower or faster than the
# file says and asymmetric (spin-down 0.7-1.6x spin-up), a thrust curve with a linear term
# (0-45 % of the thrust, the Crazyflie's is 43 %) the controller's k_f w^2 model does not
# know; the controller told a mass 0.7-1.3x, an inertia 0.5-1.5x, a motor lag 0.5-2x and a
# thrust scale 0.8-1.2x of the truth; with and without the motor outputs reported; the
# examples' gyro noise. tools/reproduce/actuators.py flies it for every controller (the same
# draws: each run's numbers depend on the seed and its index only) and pairs the runs.
#   sitl-plant campaign examples/campaign-actuators.yaml -o actuators.csv
#   python tools/reproduce/actuators.py --campaign examples/campaign-actuators.yaml
scenario:
  airframe: seed000-quad
  controller:
    type: icl
    belief: {motor: {thrust_linear: 0.0}}   # the controllers' model: k_f w^2
  trajectory: {type: waypoints, segment_s: 2.5, repeat: 4, yaw_amplitude_deg: 30,
               yaw_period_s: 4.0,
               points: [[0, 0, -1.5], [0.6, -0.6, -1.5], [0, 0.6, -1.5], [-0.6, -0.6, -1.5],
                        [0, 0, -1.5]]}
  sensors: {gyro_noise_std: 0.005}
  duration_s: 40
  metrics_from_s: 20
runs: 500
seed: 32
vary:
  airframe: {grid: [crazyflie, generic-quad-x, seed000-quad, seed003-quad, heavy-quad-25kg]}
  airframe.scale.motor.time_constant: {uniform: [0.5, 2.0]}
  airframe.motor.time_constant_down_ratio: {uniform: [0.7, 1.6]}
  airframe.motor.thrust_linear: {uniform: [0.0, 0.45]}
  controller.belief.scale.mass: {uniform: [0.7, 1.3]}
  controller.belief.scale.inertia: {uniform: [0.5, 1.5]}
  controller.belief.scale.motor.time_constant: {uniform: [0.5, 2.0]}
  controller.belief.scale.motor.k_f: {uniform: [0.8, 1.2]}
  sensors.motor_outputs: {choice: [true, false]}
