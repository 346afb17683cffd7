# crazyflie: a Crazyflie 2.x class nano quadrotor (about 30 g), as parameterised in RotorPy
#   (Folk et al., "RotorPy: A Python-based Multirotor Simulator with Aerodynamics", 2023,
#   rotorpy/vehicles/crazyflie_params.py), whose rotor constants cite Förster, "System
#   Identification of the Crazyflie 2.0 Nano Quadrocopter", ETH Zurich, 2015.
# Mass 0.03 kg; inertia diag(1.43e-5, 1.43e-5, 2.89e-5) kg m^2 as published (J_xx + J_yy is 1 %
#   below J_zz, a rounding: accepted with a warning); X configuration; motor to centre 4.6 cm
#   (Bitcraze: 92 mm motor to motor on the diagonal).
# Rotors: k_f = 2.3e-8 N/(rad/s)^2, k_m = 7.8e-10 N m/(rad/s)^2, 0..2500 rad/s (thrust-to-weight
#   1.95); motor time constant 72 ms, RotorPy's tau_m for this vehicle (crazyflie_params.py),
#   and about what a first-order fit from command to thrust gives on Crazyflie 2.x logs
#   (74 ms). The file said 15 ms before, a light-prop guess no measurement supports; the
#   controllers' gains slow down for the lag (companion.control.geometric).
# Aerodynamics, as RotorPy publishes them for this vehicle: rotor drag (H-force)
#   k_d = 10.2506e-7 N/(rad/s m/s) and induced inflow k_z = 7.553e-7 N/(rad/s m/s); no
#   translational lift, flapping or parasitic drag given. At hover (1790 rad/s) and 1.5 m/s the
#   H-force is 11 mN, 3.7 % of the weight.
name: crazyflie
mass: 0.03
inertia: [1.43e-5, 1.43e-5, 2.89e-5]
com_offset: [0.0, 0.0, 0.0]
geometry: quad_x
arm_length: 0.046
drag: [0.0, 0.0, 0.0]
motor:
  model: first_order
  k_f: 2.3e-8
  k_m: 7.8e-10
  speed_min: 0.0
  speed_max: 2500.0
  time_constant: 0.072
aerodynamics:
  rotor_drag: 10.2506e-7
  inflow: 7.553e-7
