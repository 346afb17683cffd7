"""Adaptive backstepping (seed 001): the derivation by finite differences, and the seed's run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.backstepping import backstepping_law, saturation
from companion.geometry import quat_to_rotmat, rotvec_to_quat
from companion.trajectory import Figure8, YawMotion
from companion.types import GRAVITY_M_S2
from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import scenario_from_mapping

K1, C2, C3, C4, GAMMA, P_MAX = 1.0, 2.0, 2.0, 2.0, 0.5, 1.0
FD_H = 1e-6  # central differences: truncation ~h², rounding ~1e-16/h ≈ 1e-10
FD_ATOL = 1e-5  # on O(1) derivatives of tanh


def test_saturation_derivatives():
    e = np.array([-2.3, -0.4, 0.0, 0.7, 3.1])
    s0, s1, s2, s3 = saturation(e, P_MAX)
    fd = lambda k: (saturation(e + FD_H, P_MAX)[k] - saturation(e - FD_H, P_MAX)[k]) / (2 * FD_H)  # noqa: E731
    np.testing.assert_allclose(fd(0), s1, atol=FD_ATOL)
    np.testing.assert_allclose(fd(1), s2, atol=FD_ATOL)
    np.testing.assert_allclose(fd(2), s3, atol=FD_ATOL)
    assert np.all(np.abs(s0) < P_MAX)


def test_error_dynamics_match_the_derivation():
    """d/dt e₁..e₄ along the model equal the closed loop of the module docstring."""
    rng = np.random.default_rng(11)
    traj = Figure8([-5, 0, -10], [10, -5], 2 * math.pi / 0.2, 0.0, YawMotion(), math.pi / 2)
    m, g_c = 1.0, 1.05 * GRAVITY_M_S2
    b_true = np.array([3.4, 3.4, 0.0])
    for trial in range(10):
        t = rng.uniform(0, 30)
        flat = traj.reference(t).flat_ned
        p = flat[0] + rng.standard_normal(3) * (0.3 if trial < 5 else 3.0)  # in and out of σ
        v = flat[1] + rng.standard_normal(3) * 0.5
        q = rotvec_to_quat(rng.standard_normal(3) * 0.2)
        w = rng.standard_normal(3) * 0.3
        thrust, thrust_rate = 10.0 + rng.standard_normal(), rng.standard_normal()
        b_hat = b_true + rng.standard_normal(3)
        r = quat_to_rotmat(q)
        u_bar, b_hat_dot, *e = backstepping_law(p, v, r, w, flat, thrust, thrust_rate, b_hat,
                                                m, g_c, K1, C2, C3, C4, GAMMA, P_MAX)
        tau = np.array([u_bar[1], u_bar[2], 0.3])
        # The truth: p̈ = g e3 − T r3/m + b/m with the true g; the controller's g_c is off,
        # so b_eff = b + m (g − g_c) e3 is what b̂ must learn.
        b_eff = b_true + m * (GRAVITY_M_S2 - g_c) * np.array([0, 0, 1.0])
        acc = g_c * np.array([0, 0, 1.0]) - thrust / m * r[:, 2] + b_eff / m

        def errors(s):
            rs = r @ quat_to_rotmat(rotvec_to_quat(w * s + 0.5 * tau * s * s))
            fs = traj.reference(t + s).flat_ned
            out = backstepping_law(p + v * s + 0.5 * acc * s * s, v + acc * s, rs, w + tau * s,
                                   fs, thrust + thrust_rate * s + 0.5 * u_bar[0] * s * s,
                                   thrust_rate + u_bar[0] * s, b_hat + b_hat_dot * s, m, g_c,
                                   K1, C2, C3, C4, GAMMA, P_MAX)
            return out[2:]

        numeric = [(a - b) / (2 * FD_H) for a, b in zip(errors(FD_H), errors(-FD_H))]
        e1, e2, e3, e4 = e
        s0, s1, s2, _ = saturation(e1, P_MAX)
        beta = (b_eff - b_hat) / m
        x2 = v - flat[1]
        b2 = 1.0 / K1
        b3 = b2 + s1 / C2
        b4 = b3 + (s1 + (2 * s2 * x2 + K1) / C2 + 1 / K1) / C3
        d3 = 1.0 / (C2 * K1)
        expected = [
            K1 * (e2 - s0),
            -K1 * e1 - C2 * e2 + C2 * e3 + b2 * beta,
            -e2 - C3 * e3 + C3 * e4 + b3 * beta + d3 * b_hat_dot / m,
            -e3 - C4 * e4 + b4 * beta,
        ]
        for i, (num, exp) in enumerate(zip(numeric, expected)):
            # 1e-4 relative: central differences at h = 1e-6 through four nested derivatives
            np.testing.assert_allclose(num, exp, atol=1e-4 * max(1.0, np.abs(exp).max()),
                                       err_msg=f"d/dt e{i + 1}, trial {trial}")


def seed_run(yaw: str, duration: float = 60.0):
    doc = {"airframe": {"base": "generic-quad-x", "drag": 0.0},
           "controller": {"type": "backstepping",
                          "backstepping": {"yaw": yaw, "gravity_m_s2": 1.05 * GRAVITY_M_S2}},
           "trajectory": {"type": "figure8", "center": [-5, 0, -10], "size": [10, -5],
                          "period_s": 2 * math.pi / 0.2, "ramp_s": 0, "phase_deg": 90},
           "initial": {"position": [0, 0, -2]},
           "wind": {"force_n": [4.76 / math.sqrt(2), 4.76 / math.sqrt(2), 0.0]},
           "duration_s": duration, "control_rate_hz": 250}
    return run(scenario_from_mapping(doc, "seed001"))


@pytest.fixture(scope="module")
def runs():
    return {yaw: seed_run(yaw) for yaw in ("zero_sideslip", "rate_damping")}


def test_disturbance_estimate_converges_and_tracking_follows(runs):
    r = runs["zero_sideslip"]
    t = r.column("t_s")
    b_eff = np.array([4.76 / math.sqrt(2), 4.76 / math.sqrt(2), -0.05 * 1.0 * GRAVITY_M_S2])
    b_hat = np.column_stack([r.column(f"est_b_{a}_n") for a in "ned"])
    rel = np.linalg.norm(b_hat - b_eff, axis=1) / np.linalg.norm(b_eff)
    assert rel[t >= 20.0].max() < 0.05  # the issue: within 5 % (measured: from 4 s on)
    err = np.linalg.norm(r.timeseries[:, 1:4] - r.timeseries[:, 4:7], axis=1)
    assert err[0] == pytest.approx(8.0)  # starts in the saturated region (p_max = 1 m)
    assert err[t >= 40.0].max() < 0.01  # seed notes: ‖e₁‖ < 1 cm late in the run
    print(f"backstepping: b̂ within 5 % after t = {t[np.where(rel > 0.05)[0][-1] + 1]:.1f} s; "
          f"error after 40 s {err[t >= 40].max() * 1e3:.2f} mm")


def test_zero_sideslip_yaw_drives_the_lateral_velocity_to_zero(runs):
    def lateral(r):
        q, v = r.timeseries[:, 13:17], r.timeseries[:, 7:10]
        t = r.column("t_s")
        return np.array([abs((quat_to_rotmat(a).T @ b)[1]) for a, b in zip(q[t >= 40], v[t >= 40])])

    sideslip = lateral(runs["zero_sideslip"]).max()
    damping = lateral(runs["rate_damping"]).max()
    assert sideslip < 0.01  # seed notes: |v_y| < 1 cm/s in steady state
    assert damping > 10 * sideslip
    print(f"|v_y| after 40 s: zero sideslip {sideslip * 100:.2f} cm/s, rate damping "
          f"{damping * 100:.1f} cm/s")
