"""ICL adaptive geometric controller (seed 000): exactness, Lyapunov decrease, convergence."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from companion.airframes import load_airframe
from companion.allocation import Mixer
from companion.config import Section
from companion.control import build_controller
from companion.control.geometric import GeometricController
from companion.control.icl import (N_J, N_ROT, AdaptationGains, ICLController, inertia_from_parameters,
                                  offset_moment, rate_quadratics, rotational_increments,
                                  rotational_regressor)
from companion.control.icl_kernels import in_plane_moment
from companion.estimation.actuators import applied_wrench
from companion.estimation.history import HistoryConfig, HistoryStack
from companion.estimation.projection import project_inertia
from companion.geometry import cross
from companion.trajectory import Figure8, YawMotion
from companion.types import VehicleState
from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import scenario_from_mapping
from sitl_plant.physics.plant import Plant

EXACT = 1e-12  # conventions: an adaptive law at the truth equals the nominal law to 1e-12
TRUE_J = np.array([0.013, 0.013, 0.024])
WRONG_BELIEF = {"mass": 0.7 * 1.16, "inertia": [0.013 * 1.5, 0.013 * 0.7, 0.024 * 0.5]}
SEED_LOOP = {"type": "waypoints",
             "points": [[0, 0, -1], [0.6, -0.6, -1], [0, 0.6, -1], [-0.6, -0.6, -1], [0, 0, -1]],
             "segment_s": 2.5, "repeat": 7, "yaw_amplitude_deg": 30, "yaw_period_s": 4.0}
# Thresholds from the issue ("What must be shown"), asserted on shorter runs than the script's.
MASS_TOL_NOISE_FREE = 0.005
MASS_TOL_NOISY = 0.01
INERTIA_TOL_NOISE_FREE = 0.03
INERTIA_TOL_NOISY = 0.08
Z_ERROR_ICL_M = 0.005


def seed_run(controller="icl", duration=60, sensors=None, events=None, **controller_keys):
    doc = {"airframe": "seed000-quad",
           "controller": {"type": controller, "belief": WRONG_BELIEF, **controller_keys},
           "trajectory": copy.deepcopy(SEED_LOOP), "duration_s": duration, "seed": 3,
           "sensors": sensors or {}, "events": events or []}
    return run(scenario_from_mapping(doc, "seed000"))


def value_at(result, column, t):
    return result.column(column)[np.searchsorted(result.column("t_s"), t)]


def inertia_at(result, t):
    return result.timeseries[np.searchsorted(result.column("t_s"), t), 25:28]


@pytest.fixture(scope="module")
def states_and_refs():
    traj = Figure8([0, 0, -1.5], [1.2, 0.6], 4.0, 0.0, YawMotion(0.2, 0.6, 3.0, 0.0))
    rng = np.random.default_rng(5)
    out = []
    for t in np.linspace(0.5, 7.5, 40):
        q = rng.standard_normal(4) * 0.1 + np.array([1.0, 0, 0, 0])
        state = VehicleState(t, traj.reference(t).p_ned_m + rng.standard_normal(3) * 0.05,
                             rng.standard_normal(3) * 0.2, q / np.linalg.norm(q),
                             rng.standard_normal(3) * 0.5)
        out.append((t, state, traj.reference(t)))
    return out


def test_rotational_regressor_reproduces_the_nominal_feedforward():
    """``Y_J θ_J = J Ω̄ − Ω × JΩ`` for any symmetric J, products of inertia included."""
    rng = np.random.default_rng(1)
    for _ in range(100):
        omega, obar = rng.standard_normal(3), rng.standard_normal(3)
        theta = np.concatenate([rng.random(3) + 0.1, 0.05 * rng.standard_normal(3)])
        j = inertia_from_parameters(theta)
        expected = j @ obar - cross(omega, j @ omega)
        np.testing.assert_allclose(rotational_regressor(omega, obar) @ theta, expected, atol=EXACT)


def test_rotational_increments_integrate_the_rigid_body_and_the_offset_moment():
    """Over an interval of motion under a constant rotor moment, a rate damping and the
    rotors' in-plane forces at a horizontal velocity, ``y_rot θ_rot`` equals ``∫ M`` with the
    applied moment about a centre of mass offset by ``c`` (exact to the trapezoidal rule's
    error: a fine step makes it small)."""
    rng = np.random.default_rng(2)
    theta_j = np.array([0.013, 0.015, 0.024, 0.0004, -0.0006, 0.0003])
    j, c, f = inertia_from_parameters(theta_j), np.array([0.012, -0.007]), 14.0
    q = np.array([0.004, 0.006, 0.003])  # aerodynamic rate damping, N m s
    m_c0 = np.array([0.02, -0.01, 0.005])  # rotor moment about the centre of mass, held
    h_plane, hv = 0.03, np.array([0.6 * 2.5, 0.6 * -1.5])  # N s; s (v_x, v_y), m/s
    w, h = rng.standard_normal(3), 1e-5
    total = np.zeros(3 * N_ROT + 3)
    for _ in range(1000):  # 10 ms in 10 µs steps, RK4
        def deriv(x):
            return np.linalg.solve(j, m_c0 - q * x - cross(x, j @ x))
        k1 = deriv(w)
        k2 = deriv(w + 0.5 * h * k1)
        k3 = deriv(w + 0.5 * h * k2)
        k4 = deriv(w + h * k3)
        w_next = w + h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        # What the rotors' thrust gives about the belief's centre: the rest is the offset's
        # and the in-plane forces' moment.
        applied = m_c0 - offset_moment(f, c) - in_plane_moment(h_plane, hv)
        total += rotational_increments(h, w, w_next, rate_quadratics(w), rate_quadratics(w_next),
                                       applied, f, np.zeros(3), np.zeros(3), hv, hv)
        w = w_next
    y, b = total[:3 * N_ROT].reshape(3, N_ROT), total[3 * N_ROT:]
    np.testing.assert_allclose(y @ np.concatenate([theta_j, c, q, np.zeros(5), [h_plane]]), b,
                               rtol=1e-8, atol=1e-12)


def test_a_thrust_curve_with_a_linear_term_is_the_beliefs_moment_plus_kappa_m_times_the_spreads():
    """Rotors whose thrust is ``a ω² + b ω`` read through the belief's ``k_f ω²``: at any rotor
    speeds (here up to 35 % apart, as a heavy quad's yaw turns them) each axis's moment is
    the belief's, in the units of its slope at the mean speed, plus ``κ_M`` times the moment
    of the spreads ``k_f (ω_i − ω̄)²`` (applied_wrench's), one ``κ_M = a / (s k_f) − 1`` for
    all three axes (rotational_increments). Exact for a centre of mass at the rotors' centre."""
    truth = load_airframe("heavy-quad-25kg")
    truth = dataclasses.replace(truth, motor=dataclasses.replace(truth.motor, thrust_linear=0.4))
    k_fb = 0.9 * truth.motor.k_f_n_s2  # the belief's k_f (k_m exact: the yaw in other units)
    belief = dataclasses.replace(truth, motor=dataclasses.replace(truth.motor, k_f_n_s2=k_fb,
                                                                  thrust_linear=0.0))
    w_min, w_max = truth.motor.speed_min_rad_s, truth.motor.speed_max_rad_s
    a, b = truth.motor.thrust_coefficients
    torque_per_thrust = truth.motor.k_m_nm_s2 / truth.motor.k_f_n_s2
    rng = np.random.default_rng(8)
    worst_without = 0.0  # the slope alone's largest error, of the moment's size
    for _ in range(20):
        speeds = rng.uniform(0.65, 1.35, 4) * 250.0
        u = (speeds - w_min) / (w_max - w_min)
        _, _, m_belief, _, spread = applied_wrench(speeds, u, 0.004, k_fb, w_min, w_max, 0.05,
                                                   belief.allocation_matrix())
        true_moment = (truth.allocation_matrix() @ truth.motor.thrust_for_speed(speeds))[1:]
        w_mean = speeds.mean()
        slope = (2.0 * a * w_mean + b) / (2.0 * k_fb * w_mean)  # true over believed, at w̄
        kappa_m = a / (slope * k_fb) - 1.0
        units = np.array([slope, slope, slope * torque_per_thrust * k_fb / truth.motor.k_m_nm_s2])
        np.testing.assert_allclose(true_moment, units * (m_belief + kappa_m * spread[1:]),
                                   rtol=1e-9, atol=1e-9)
        worst_without = max(worst_without, float(np.max(np.abs(true_moment - units * m_belief))
                                                 / np.max(np.abs(true_moment))))
    assert worst_without > 0.05


def test_a_wrong_motor_lag_is_the_lag_columns_not_the_inertias():
    """Rotors with a lag τ read through a belief's τ_b: the moment rebuilt through τ_b is
    ``M_b = M + (τ − τ_b) L_b(Ṁ)`` exactly (L_b the belief's lag), and with ``Ṁ = J Ω̈``
    the lag columns (the change of the gyro's rate of change through L_b) carry
    ``(τ − τ_b) J_ii``; the inertia's columns stay the truth's. One axis (no gyroscopic
    term, whose own lag the columns leave out), moment steps every 20 ms, 20 µs steps."""
    rng = np.random.default_rng(3)
    j_xx, tau, tau_b, h = 0.015, 0.06, 0.10, 2e-5
    m_true = m_belief = 0.0
    w, wdot, lagged = np.zeros(3), np.zeros(3), np.zeros(3)
    total = np.zeros(3 * N_ROT + 3)
    for step in range(30000):  # 0.6 s
        if step % 1000 == 0:
            command = rng.uniform(-0.02, 0.02)
        m_true_next = command + (m_true - command) * np.exp(-h / tau)
        m_belief_next = command + (m_belief - command) * np.exp(-h / tau_b)
        w_next = w + np.array([0.5 * (m_true + m_true_next) * h / j_xx, 0.0, 0.0])
        wdot = (w_next - w) / h
        change = (1.0 - np.exp(-h / tau_b)) * (wdot - lagged) if step else np.zeros(3)
        lagged = lagged + change if step else wdot
        applied = np.array([0.5 * (m_belief + m_belief_next), 0.0, 0.0])
        total += rotational_increments(h, w, w_next, rate_quadratics(w), rate_quadratics(w_next),
                                       applied, 0.0, np.zeros(3), change, np.zeros(2),
                                       np.zeros(2))
        w, m_true, m_belief = w_next, m_true_next, m_belief_next
    y, b = total[:3 * N_ROT].reshape(3, N_ROT), total[3 * N_ROT:]
    theta = np.zeros(N_ROT)
    theta[0], theta[N_J + 7] = j_xx, (tau - tau_b) * j_xx
    residual = abs(y[0] @ theta - b[0])
    without = theta.copy()
    without[N_J + 7] = 0.0
    print(f"with the lag column {residual:.3e}, without {abs(y[0] @ without - b[0]):.3e}")
    assert residual <= 1e-3 * np.sum(np.abs(y[0] * theta))
    assert abs(y[0] @ without - b[0]) > 100.0 * residual


def test_a_yaw_moment_in_other_units_is_explained_by_the_rows_own_j_zz():
    """A belief whose k_m / k_f is off by r reads the yaw moment r times the truth: the yaw
    row then says J_zz r, and the roll and pitch rows' gyroscopic terms, which need the true
    J_zz, get it through δ_zz = (1 − r) J_zz (exact for J_xx = J_yy, no products)."""
    rng = np.random.default_rng(5)
    j = np.diag([0.015, 0.015, 0.028])
    r, h = 1.25, 1e-5
    m0 = np.array([0.02, -0.015, 0.004])
    w = rng.standard_normal(3)
    total = np.zeros(3 * N_ROT + 3)
    for _ in range(1000):
        def deriv(x):
            return np.linalg.solve(j, m0 - cross(x, j @ x))
        k1 = deriv(w)
        k2 = deriv(w + 0.5 * h * k1)
        k3 = deriv(w + 0.5 * h * k2)
        k4 = deriv(w + h * k3)
        w_next = w + h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        read = m0 * np.array([1.0, 1.0, r])  # the yaw moment in the belief's torque units
        total += rotational_increments(h, w, w_next, rate_quadratics(w), rate_quadratics(w_next),
                                       read, 0.0, np.zeros(3), np.zeros(3), np.zeros(2),
                                       np.zeros(2))
        w = w_next
    y, b = total[:3 * N_ROT].reshape(3, N_ROT), total[3 * N_ROT:]
    theta = np.concatenate([[0.015, 0.015, 0.028 * r, 0.0, 0.0, 0.0], np.zeros(5),
                            [(1.0 - r) * 0.028], np.zeros(5)])
    np.testing.assert_allclose(y @ theta, b, rtol=1e-8, atol=1e-12)
    without = theta.copy()
    without[N_J + 5] = 0.0
    assert np.max(np.abs(y @ without - b)) > 1e3 * np.max(np.abs(y @ theta - b))


def test_icl_at_the_truth_equals_the_geometric_controller(states_and_refs):
    truth = load_airframe("seed000-quad")
    geometric = GeometricController(truth)
    for variant in ("icl", "adaptive"):
        icl = ICLController(truth, variant=variant)
        for t, state, ref in states_and_refs:
            icl.reset()  # estimates at the truth (the belief), before any adaptation
            a, b = icl.update(t, state, ref), geometric.update(t, state, ref)
            assert abs(a.thrust_n - b.thrust_n) < EXACT
            np.testing.assert_allclose(a.moment_frd_nm, b.moment_frd_nm, rtol=0, atol=EXACT)
            np.testing.assert_allclose(a.q_sp_ned_frd, b.q_sp_ned_frd, rtol=0, atol=EXACT)


def test_lyapunov_function_is_non_increasing_with_exact_data():
    """Seed 000's V = V1 + V2 along a closed loop with exact, noise-free data, for the law as
    published (``adaptation.model: seed``: diagonal inertia, fixed ICL gain, no offset).

    Near-ideal actuators (1 ms rotor lag, which the controller's wrench model knows exactly),
    control at 1 kHz, physics at 4 kHz, scalar gains; c1 = c2 = 0.1 meet the seed's bounds
    (C1 < 2.1, C2 < 8.2 for these gains and this vehicle, with α = 0.1).
    """
    truth = load_airframe({"base": "seed000-quad", "motor": {"time_constant": 0.001}})
    belief = load_airframe({"base": "seed000-quad", "motor": {"time_constant": 0.001},
                            **WRONG_BELIEF})
    kx, kv, kr, kw = 9.31, 6.86, 3.0, 0.5
    ctl = build_controller("icl", belief, Section({"gains": {"kx": kx, "kv": kv, "kr": kr,
                                                             "komega": kw},
                                                   "adaptation": {"model": "seed"}}, "test"))
    mixer = Mixer(belief)
    traj = Figure8([0, 0, -2], [1.2, 0.6], 8.0, 8.0, YawMotion(0.0, 0.5, 4.0, 4.0))
    plant = Plant(truth, 4000.0)
    plant.reset([0.05, -0.05, -1.95], np.zeros(3), [1, 0, 0, 0], np.zeros(3))
    m, j = truth.mass_kg, truth.inertia_kg_m2
    a = ctl.adaptation
    u = np.full(4, truth.hover_command)
    values = []
    for k in range(30_000):
        t = k * 0.001
        state = VehicleState(t, plant.p_ned_m, plant.v_ned_m_s, plant.q_ned_frd,
                             plant.omega_frd_rad_s, motor_outputs=u)
        cmd = ctl.update(t, state, traj.reference(t))
        d, s = ctl.diagnostics, ctl.state
        tm, tj = m - s.theta_m, TRUE_J - s.theta_j[:3]
        values.append(0.5 * kx * d.e_x @ d.e_x + 0.5 * m * d.e_v @ d.e_v
                      + a.c1 * m * d.e_x @ d.e_v + 0.5 * tm * tm / a.gamma_m
                      + 0.5 * d.e_omega @ j @ d.e_omega + kr * d.psi
                      + a.c2 * d.e_r @ j @ d.e_omega + 0.5 * tj @ (tj / a.gamma_j))
        u = mixer.motor_commands(cmd.thrust_n, cmd.moment_frd_nm)
        plant.step(u, 4)
    v = np.array(values)
    increase = np.diff(v).max()
    # Measured: the largest one-step increase is 2e-12 V(0), once V has fallen to ~1e-9 V(0)
    # (zero-order hold and Euler discretisation at the bottom of the descent); 1e-9 V(0)
    # bounds it with margin while a real increase (a sign error) would be ~1e-3 V(0).
    assert increase < 1e-9 * v[0]
    assert v[-1] < 1e-6 * v[0]
    assert ctl.state.theta_m == pytest.approx(m, rel=1e-4)
    print(f"Lyapunov: V {v[0]:.3f} -> {v[-1]:.2e}; largest step increase {increase:.1e} "
          f"({increase / v[0]:.1e} V(0))")


@pytest.fixture(scope="module")
def noise_free():
    return {kind: seed_run(kind) for kind in ("icl", "adaptive", "geometric")}


def test_icl_converges_noise_free(noise_free):
    result = noise_free["icl"]
    assert result.status == "ok"
    mass_err = abs(value_at(result, "est_mass_kg", 30.0) / 1.16 - 1)
    inertia_err = np.abs(inertia_at(result, 60.0 - 0.01) / TRUE_J - 1)
    assert mass_err <= MASS_TOL_NOISE_FREE
    assert np.all(inertia_err <= INERTIA_TOL_NOISE_FREE)
    assert result.tracking["z_steady_state_error_m"] <= Z_ERROR_ICL_M
    print(f"ICL noise-free: mass error at 30 s {mass_err:.2%}, inertia errors at 60 s "
          f"{np.round(inertia_err * 100, 2)} %, z steady {result.tracking['z_steady_state_error_m'] * 100:.3f} cm")


def test_adaptive_alone_does_not_converge_but_icl_does(noise_free):
    icl, adaptive = noise_free["icl"], noise_free["adaptive"]
    icl_err = np.abs(inertia_at(icl, 59.99) / TRUE_J - 1)
    adaptive_err = np.abs(inertia_at(adaptive, 59.99) / TRUE_J - 1)
    assert adaptive_err.max() > 0.25  # still far off on some axis after a minute
    assert adaptive_err.max() > 10 * icl_err.max()
    print(f"inertia error at 60 s: adaptive {np.round(adaptive_err * 100, 1)} %, "
          f"icl {np.round(icl_err * 100, 2)} %")


def test_geometric_with_the_same_wrong_belief_sits_far_below(noise_free):
    z = noise_free["geometric"].tracking["z_steady_state_error_m"]
    # k_z scaled to the 0.812 kg belief: e_z = 0.348 kg g / (8.53 * 0.7) = 57 cm.
    assert z == pytest.approx(0.348 * 9.80665 / (8.53 * 0.7), rel=0.05)
    assert z > 100 * noise_free["icl"].tracking["z_steady_state_error_m"]
    print(f"z steady-state error: geometric {z * 100:.1f} cm vs icl "
          f"{noise_free['icl'].tracking['z_steady_state_error_m'] * 100:.3f} cm")


def test_icl_with_imu_noise_and_the_rate_estimator():
    noisy = {"gyro_noise_std": 0.01, "accel_noise_std": 0.1, "position_noise_std": 0.002,
             "velocity_noise_std": 0.02}
    result = seed_run("icl", sensors=noisy)
    mass_err = abs(value_at(result, "est_mass_kg", 30.0) / 1.16 - 1)
    inertia_err = np.abs(inertia_at(result, 59.99) / TRUE_J - 1)
    assert mass_err <= MASS_TOL_NOISY
    assert np.all(inertia_err <= INERTIA_TOL_NOISY)
    print(f"ICL with noise: mass error {mass_err:.2%}, inertia errors "
          f"{np.round(inertia_err * 100, 2)} %")


def test_payload_step_is_learnt_within_15_s():
    result = seed_run("icl", duration=60, events=[{"t": 35.0, "payload": {"mass": 0.29}}])
    t = result.column("t_s")
    err = np.abs(result.column("est_mass_kg") / result.column("truth_mass_kg") - 1)
    outside = np.where((t >= 35.0) & (err > 0.02))[0]
    recovery = t[outside[-1]] - 35.0 if len(outside) else 0.0
    assert recovery <= 15.0
    assert err[-1] < 0.005
    print(f"+25 % payload: mass estimate back within 2 % after {recovery:.1f} s")


def test_projection_keeps_inertia_physical():
    lo, hi = np.full(3, 0.001), np.full(3, 1.0)
    out = project_inertia(np.array([0.01, 0.01, 0.05]), lo, hi, 0.0)
    assert out[2] <= out[0] + out[1] + 1e-15
    np.testing.assert_allclose(project_inertia(np.array([1e-6, 0.02, 0.02]), lo, hi, 0.0)[0],
                               0.001)
    inside = np.array([0.013, 0.013, 0.024])
    np.testing.assert_array_equal(project_inertia(inside, lo, hi, 0.0), inside)


def test_the_triangle_allows_for_the_yaw_moments_units():
    """J_zz is learnt in the belief's k_m units, J_xx and J_yy in its k_f's: with the ratio
    known to 30 %, J_zz may reach 1.3 (J_xx + J_yy), no further, and the roll and pitch
    inertia may exceed the other two by 30 % of J_zz."""
    lo, hi = np.full(3, 1e-4), np.full(3, 1.0)
    in_units = np.array([0.014, 0.016, 0.034])  # seed 000's quad with k_f believed 15 % low
    np.testing.assert_array_equal(project_inertia(in_units, lo, hi, 0.3), in_units)
    assert project_inertia(in_units, lo, hi, 0.0)[0] > in_units[0]  # the exact triangle moves it
    out = project_inertia(np.array([0.01, 0.01, 0.05]), lo, hi, 0.3)
    np.testing.assert_allclose(out[2], 1.3 * (out[0] + out[1]), rtol=1e-12)
    out = project_inertia(np.array([0.05, 0.01, 0.02]), lo, hi, 0.3)
    np.testing.assert_allclose(out[0], out[1] + 1.3 * out[2], rtol=1e-12)


def test_history_stack_selection_raises_the_smallest_eigenvalue():
    # The selection alone: with the outlier rule the rich window, whose leverage along the
    # two directions the weak windows barely excite is far beyond what a full stack can
    # judge, would be held out (tests/test_history_outliers.py has the rule's cases).
    cfg = HistoryConfig(size=3, reject_outliers=False)
    stack = HistoryStack.empty(cfg, 3, 3)
    rng = np.random.default_rng(2)
    theta = np.array([1.0, 2.0, 3.0])
    weak = np.diag([1.0, 1e-3, 1e-3])
    for k in range(3):
        stack, _ = stack.offer(weak, weak @ theta, float(k), cfg, detect_change=False)
    before = stack.excitation
    rich = rng.standard_normal((3, 3))
    stack, _ = stack.offer(rich, rich @ theta, 3.0, cfg, detect_change=False)
    assert stack.excitation > before
    after = stack.excitation
    stack, _ = stack.offer(weak * 1e-3, weak @ theta * 1e-3, 4.0, cfg, detect_change=False)
    assert stack.excitation == after  # an uninformative window is not taken
    np.testing.assert_allclose(np.linalg.solve(stack.s_yy, stack.s_yb), theta)


def test_history_stack_restarts_after_a_change_but_not_before():
    cfg = HistoryConfig(size=10, flush_windows=3)
    stack = HistoryStack.empty(cfg, 3, 1)
    y = np.array([[0.0], [0.0], [4.9]])
    for k in range(10):
        stack, changed = stack.offer(y, (y * 1.16)[:, 0], float(k), cfg)
        assert not changed
    flags = []
    # The change falls inside window 10: it mixes the two vehicles (1.3 kg on average).
    for k, mass in zip(range(10, 13), (1.3, 1.45, 1.45)):
        stack, changed = stack.offer(y, (y * mass)[:, 0], float(k), cfg)
        flags.append(changed)
    assert flags == [False, False, True]
    assert stack.count == cfg.flush_windows - 1  # the mixed first window is not kept
    assert stack.s_yb[0] / stack.s_yy[0, 0] == pytest.approx(1.45, rel=1e-12)


def test_reset_and_restore_state():
    belief = load_airframe({"base": "seed000-quad", **WRONG_BELIEF})
    ctl = ICLController(belief, adaptation=AdaptationGains())
    saved = ctl.state
    ctl.reset(mass_kg=1.3, inertia_diag=np.array([0.01, 0.01, 0.01]))
    assert ctl.estimates().mass_kg == 1.3
    ctl.state = saved
    assert ctl.estimates().mass_kg == pytest.approx(0.812)


def test_the_estimate_vector_is_the_estimates(states_and_refs):
    """The harness records ICLController.estimate_vector (read from the state vector); it
    must hold what estimates() reports, through the base class's generic construction."""
    from companion.control.base import Controller

    belief = load_airframe({"base": "seed000-quad", **WRONG_BELIEF})
    for model in ("extended", "seed"):
        ctl = ICLController(belief, adaptation=AdaptationGains(model=model))
        for t, state, ref in states_and_refs[:10]:
            ctl.update(t, state, ref)
            np.testing.assert_array_equal(ctl.estimate_vector(), Controller.estimate_vector(ctl))
