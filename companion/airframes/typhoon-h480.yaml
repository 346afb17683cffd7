# typhoon-h480: a hexarotor in X configuration, PX4 SITL's Yuneec Typhoon H480 model
#   (PX4-SITL_gazebo-classic, models/typhoon_h480/typhoon_h480.sdf), the hexarotor that PX4's
#   SITL ships: six rotors, so that one failed rotor can be flown through.
# Mass 2.65 kg: the body's 2.02 kg, the gimbal's four links and the two legs (0.1 kg each) and
#   six 5 g rotors. Inertia about their common centre of mass (parallel-axis sum of the model's
#   links): diag(0.0354, 0.0359, 0.0351) kg m^2. That centre is 5 mm off the rotor-plane
#   centre horizontally and 0.125 m below it: both left out here (the estimators find the
#   horizontal offset; the vertical one gives no moment with the thrust along the body axis).
# Rotors at 0.243 m from the centre (rotor_1 at 0.2114, -0.1198 m); k_f = 8.54858e-6 N/(rad/s)^2
#   (motorConstant), k_m = 0.06 k_f (momentConstant), spin-up 12.5 ms and spin-down 25 ms
#   (timeConstantUp/Down), idle 100 rad/s (zero_position_armed); rotor drag 8.064e-4
#   N/(rad/s m/s) per rotor (rotorDragCoefficient).
# The model's 1500 rad/s maximum gives a thrust-to-weight of 4.4 (a simulation's margin);
#   speed_max 1007 rad/s keeps the shipped airframes' 2.0 (51.98 N of thrust).
name: typhoon-h480
mass: 2.65
inertia: [0.0354, 0.0359, 0.0351]
com_offset: [0.0, 0.0, 0.0]
geometry: hexa_x
arm_length: 0.243
drag: [0.0, 0.0, 0.0]
aerodynamics:
  rotor_drag: 8.064e-4
motor:
  model: first_order
  k_f: 8.54858e-6
  k_m: 5.129e-7
  speed_min: 100.0
  speed_max: 1007.0
  time_constant: 0.0125
  time_constant_down_ratio: 2.0
