# seed003-quad: the quadrotor of seed 003 (Graesdal, "Adaptive Quaternion Control of a Quadrotor",
# MIT 2.152; code github.com/bernhardpg/adaptive_quaternion_control_of_quadrotor).
# Mass 2.856 kg, arm 0.2 m, J = diag(0.07, 0.08, 0.12) kg m^2: the seed's numbers.
# Rotor limit: the code's 1.4 * 9.81 = 13.73 N per rotor (total 54.9 N, thrust-to-weight 1.96);
#   the code limits each torque axis to arm * 13.73 N, i.e. a + configuration.
# k_f: 13.73 N at 1000 rad/s. k_m/k_f = 0.016 m and the 20 ms lag are chosen (the seed has no
#   motor dynamics and lists them as future work). No drag in the seed's model.
name: seed003-quad
mass: 2.856
inertia: [0.07, 0.08, 0.12]
com_offset: [0.0, 0.0, 0.0]
geometry: quad_plus
arm_length: 0.2
drag: [0.0, 0.0, 0.0]
motor:
  model: first_order
  k_f: 1.373e-5
  k_m: 2.197e-7
  speed_min: 50.0
  speed_max: 1000.0
  time_constant: 0.02
