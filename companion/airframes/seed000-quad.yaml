# seed000-quad: the multirotor of seed 000 (ICL adaptive geometric control, NCRL, NYCU).
# Mass and inertia: the seed's ground truth, m = 1.16 kg, J = diag(0.013, 0.013, 0.024) kg m^2.
# Geometry: the lab's firmware (ncrl-flight-control 1ac2354, multirotor_geometry_param.c):
#   X configuration, motor to centre of gravity 16.25 cm.
# Rotor constants are not in either source: chosen for a thrust-to-weight ratio of 2.0
#   (4 x 5.688 N at 1000 rad/s), a yaw-to-thrust ratio k_m/k_f = 0.016 m (typical 10-inch props)
#   and a 20 ms spin-up lag. The seed's simulation has no drag, so none here.
# DC drive (seed 004's armature model), selectable with motor.model: dc: a 3S 2212-class motor,
#   k_t = k_e = 0.009 (about 1060 rpm/V), 0.1 ohm, 0.1 mH, rotor 3e-5 kg m^2; 10.0 V gives 1000 rad/s.
name: seed000-quad
mass: 1.16
inertia: [0.013, 0.013, 0.024]
com_offset: [0.0, 0.0, 0.0]
geometry: quad_x
arm_length: 0.1625
drag: [0.0, 0.0, 0.0]
motor:
  model: first_order
  k_f: 5.688e-6
  k_m: 9.10e-8
  speed_min: 100.0
  speed_max: 1000.0
  time_constant: 0.02
  dc:
    resistance: 0.1
    inductance: 1.0e-4
    torque_constant: 0.009
    back_emf_constant: 0.009
    viscous_friction: 1.0e-6
    rotor_inertia: 3.0e-5
    supply_voltage: 12.6
