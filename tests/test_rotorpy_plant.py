"""The estimators on physics they do not assume: RotorPy's Crazyflie (its own rotor lag,
rotor drag and induced inflow, allocation and integrator; sitl_plant.rotorpy_plant)."""

from __future__ import annotations

import numpy as np
from rotorpy.vehicles.crazyflie_params import quad_params
from scipy.spatial.transform import Rotation

from companion.airframes import load_airframe
from companion.config import Section
from companion.control import build_controller
from companion.trajectory import trajectory_from_config
from sitl_plant.rotorpy_plant import fly, vehicle_state

CF_INERTIA = np.array([quad_params["Ixx"], quad_params["Iyy"], quad_params["Izz"]])
FIGURE8 = {"type": "figure8", "center": [0, 0, -1], "size": [0.6, 0.3], "period_s": 6,
           "yaw_amplitude_deg": 30, "yaw_period_s": 4}
LEARNT_FROM_S = 20.0
# Issue 32's targets for a Crazyflie with RotorPy's 72 ms rotors told a wrong belief: the
# mass within 1 % and tracking within 2 cm after 20 s; the inertia within issue 25's 3 %
# (noise-free). Measured: 0.03 %, 0.54 cm, 0.7 %; the geometric law told the truth tracks
# 1.15 cm on the same flight, told this belief it falls away (11 m).
MASS_REL, TRACKING_RMSE_M, INERTIA_REL = 0.01, 0.02, 0.03


def test_rotorpy_frames_are_the_projects_after_a_half_turn_about_x():
    """A RotorPy body yawed +30 deg about its z (up), rolled +10 deg about its x, moving up
    and left is, in NED and FRD, yawed −30 deg, rolled +10 deg, moving up (−D) and left (−E)."""
    r = Rotation.from_euler("ZYX", [30.0, 0.0, 10.0], degrees=True)
    state = {"x": np.array([1.0, 2.0, 3.0]), "v": np.array([0.0, 0.5, 0.2]),
             "q": r.as_quat(), "w": np.array([0.1, 0.2, 0.3])}
    s = vehicle_state(0.0, state)
    np.testing.assert_allclose(s.p_ned_m, [1.0, -2.0, -3.0])
    np.testing.assert_allclose(s.v_ned_m_s, [0.0, -0.5, -0.2])
    np.testing.assert_allclose(s.omega_frd_rad_s, [0.1, -0.2, -0.3])
    w, x, y, z = s.q_ned_frd
    ned = Rotation.from_quat([x, y, z, w]).as_euler("ZYX", degrees=True)
    np.testing.assert_allclose(ned, [-30.0, 0.0, 10.0], atol=1e-9)


def test_icl_learns_rotorpys_crazyflie_from_a_wrong_belief():
    belief = load_airframe({"base": "crazyflie", "mass": 0.7 * quad_params["mass"],
                            "inertia": (CF_INERTIA * [1.5, 1.5, 0.5]).tolist()})
    controller = build_controller("icl", belief, Section({}, "rotorpy"))
    flight = fly(controller, trajectory_from_config(Section(FIGURE8, "rotorpy")), quad_params,
                 30.0)
    late = flight.t_s >= LEARNT_FROM_S
    mass_error = np.max(np.abs(flight.est_mass_kg[late] / quad_params["mass"] - 1.0))
    inertia_error = np.abs(flight.est_inertia_kg_m2[-1] / CF_INERTIA - 1.0)
    rmse = flight.tracking_rmse_m(LEARNT_FROM_S)
    print(f"RotorPy Crazyflie: mass within {100 * mass_error:.2f} %, inertia "
          f"{np.round(100 * inertia_error, 1).tolist()} %, RMSE {100 * rmse:.2f} cm")
    assert mass_error <= MASS_REL
    assert np.all(inertia_error <= INERTIA_REL)
    assert rmse <= TRACKING_RMSE_M
