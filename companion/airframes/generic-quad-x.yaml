# generic-quad-x: a generic 1 kg quadrotor in X configuration (450 mm class frame, 9-10 inch props).
# Inertia from a point-mass model of four 0.06 kg motor/prop sets at 0.17 m plus a 0.6 kg central
#   box (0.15 x 0.15 x 0.06 m), rounded: J = diag(0.0075, 0.0075, 0.013) kg m^2.
# Thrust-to-weight 2.0: 4 x 4.903 N at 1100 rad/s; k_m/k_f = 0.016 m; 25 ms spin-up lag.
# Linear drag 0.12 N/(m/s) horizontally and 0.2 N/(m/s) vertically (rotor drag plus body),
#   so about 0.6 N of drag at 5 m/s.
# DC drive: 4S 2216-class motor, k_t = k_e = 0.0115 (about 830 rpm/V), 0.12 ohm, 0.12 mH.
name: generic-quad-x
mass: 1.0
inertia: [0.0075, 0.0075, 0.013]
com_offset: [0.0, 0.0, 0.0]
geometry: quad_x
arm_length: 0.17
drag: [0.12, 0.12, 0.2]
motor:
  model: first_order
  k_f: 4.052e-6
  k_m: 6.483e-8
  speed_min: 100.0
  speed_max: 1100.0
  time_constant: 0.025
  dc:
    resistance: 0.12
    inductance: 1.2e-4
    torque_constant: 0.0115
    back_emf_constant: 0.0115
    viscous_friction: 1.0e-6
    rotor_inertia: 3.5e-5
    supply_voltage: 16.8
