# heavy-quad-25kg: a 25 kg heavy-lift quadrotor (agricultural / cargo class, 30-inch props).
# Inertia from a point-mass model: four 1.5 kg motor/prop/arm sets at 0.6 m plus a 19 kg
#   central body (0.4 x 0.4 x 0.3 m box), J = diag(1.48, 1.48, 2.67) kg m^2.
# Rotors: thrust-to-weight 2.0 (4 x 122.6 N at 400 rad/s: k_f = 7.66e-4 N/(rad/s)^2),
#   k_m / k_f = 0.03 m (large props), 40-400 rad/s, 80 ms spin-up (large motors and props).
name: heavy-quad-25kg
mass: 25.0
inertia: [1.48, 1.48, 2.67]
com_offset: [0.0, 0.0, 0.0]
geometry: quad_x
arm_length: 0.6
drag: [0.0, 0.0, 0.0]
motor:
  model: first_order
  k_f: 7.66e-4
  k_m: 2.3e-5
  speed_min: 40.0
  speed_max: 400.0
  time_constant: 0.08
