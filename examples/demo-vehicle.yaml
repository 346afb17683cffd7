# The vehicle of `make demo`: seed 000's quadrotor (1.16 kg) served as a PX4 SITL vehicle,
# with a 0.29 kg payload (+25 %) attached at t = 40 s of vehicle time. With realistic IMU
# noise on the gyro and accelerometer.
airframe: seed000-quad
controller: {type: geometric}          # unused by `serve`: the companion flies it
trajectory: {type: hover, position: [0, 0, -2.5]}
sensors: {gyro_noise_std: 0.005, accel_noise_std: 0.05}
events:
  - {t: 40, payload: {mass: 0.29}}
duration_s: 120
seed: 7
