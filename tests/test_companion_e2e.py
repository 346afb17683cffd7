"""End to end: `companion run` flies the served vehicle (lockstep) with ICL, from a belief
30 % light and 50 % off in inertia: PX4 in torque and rate mode, ArduPilot in GUIDED.

The plant attaches a +25 % payload mid-flight. A separate pymavlink listener on the plant's
ground-station port reads the companion's EST_* values, which the plant forwards from the
offboard link, and checks them against the truth.
"""

from __future__ import annotations

import contextlib
import json
import pickle
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from companion.config import load_config
from companion.daemon.flight_config import flight_config_from_mapping
from companion.daemon.service import CompanionService
from tests.test_companion_service import FakeLink
from tests.sitl_server import (GCS_PEER, OFFBOARD_PEER, Companion, mavutil, pymavlink_link,
                                refused_flight, sitl, wait_message, worker_instance)

INSTANCE = worker_instance(12)  # (to 28: INSTANCE + offset)
PAYLOAD_T_S = 35.0
TRUE_MASS = 1.16
TRUE_J = np.array([0.013, 0.013, 0.024])
CONTROLLER_RMSE_M = 0.10  # measured 1.4-3.7 cm; 10 cm would mean a controller or mode is off
SITL_SCENARIO = f"""
airframe: seed000-quad
controller: {{type: geometric}}
trajectory: {{type: hover, position: [0, 0, -2.5]}}
events:
  - {{t: {PAYLOAD_T_S}, payload: {{mass: {0.25 * TRUE_MASS}}}}}
duration_s: 100
"""
FLIGHT = """
airframe: seed000-quad
controller: {type: icl, belief: {mass: 0.812, inertia: [0.0195, 0.0091, 0.012]}}
trajectory: {type: figure8, center: [0, 0, -2.5], size: [1.2, 0.6], period_s: 8,
             yaw_amplitude_deg: 30, yaw_period_s: 4}
duration_s: 45
on_complete: hold
"""


def fly_companion(tmp_path, instance, flight, plant_args=(), companion_args=(),
                  sitl_scenario=SITL_SCENARIO):
    """Run ``companion run`` against a served vehicle (lockstep) to the end of its flight and
    collect the EST_* values a ground-station listener receives. Returns (process, estimates).

    The vehicle starts once the daemon is ready, so the scenario's payload (t = 35 s) comes in
    flight whatever the compile time of a cold cache."""
    (tmp_path / "sitl.yaml").write_text(sitl_scenario)
    (tmp_path / "flight.yaml").write_text(flight)
    estimates = []
    daemon = Companion("--connect", f"udpin://127.0.0.1:{OFFBOARD_PEER + instance}", "--config",
                       str(tmp_path / "flight.yaml"), "--run-dir", str(tmp_path / "run"),
                       *companion_args)
    try:
        daemon.wait_ready()
        with sitl(instance, 4.0, "--lockstep", "--scenario", str(tmp_path / "sitl.yaml"),
                  "--duration", "90", *plant_args):
            gcs = pymavlink_link(GCS_PEER + instance)
            stop = threading.Event()

            def listen():  # keep reading, or the socket fills and drops what matters
                while not stop.is_set():
                    msg = gcs.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=0.2)
                    if msg is not None:
                        estimates.append((msg.time_boot_ms / 1000.0, msg.name, msg.value))

            listener = threading.Thread(target=listen, daemon=True)
            listener.start()
            try:
                daemon.wait(120)
            finally:
                stop.set()
                listener.join(5)
                gcs.close()
    finally:
        daemon.wait(10)
    return daemon, estimates


def check_estimates(proc, estimates, inertia_tolerance=None):
    """The issue's figures: streamed EST_MASS within 2 % of the truth within 15 s after the
    payload step; returns (recovery time, final mass, inertia, tracking RMSE)."""
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["completed"]  # the whole plan flown under external control
    mass = [(t, v) for t, name, v in estimates if name == "EST_MASS"]
    assert len(mass) > 100  # ~10 Hz for 45 s, forwarded to the ground station
    after = [(t, v) for t, v in mass if t >= PAYLOAD_T_S]
    truth_after = 1.25 * TRUE_MASS
    outside = [t for t, v in after if abs(v / truth_after - 1) > 0.02]
    recovery = (max(outside) - PAYLOAD_T_S) if outside else 0.0
    assert recovery <= 15.0  # the issue: within 2 % within 15 s after the step
    assert abs(after[-1][1] / truth_after - 1) < 0.005  # and settled on it by the end
    j = np.array(summary["inertia"])
    if inertia_tolerance is not None:
        assert np.all(np.abs(j / TRUE_J - 1) < inertia_tolerance)
    return recovery, after[-1][1], j, summary["tracking_rmse_m"]


def report(label, recovery, mass, j, rmse):
    print(f"{label}: mass back within 2 % {recovery:.1f} s after the payload; final mass "
          f"{mass:.4f} kg (truth {1.25 * TRUE_MASS:.3f}); inertia {np.round(j, 5).tolist()}; "
          f"tracking RMSE {rmse * 100:.1f} cm")


def test_px4_torque_mode_learns_mass_and_inertia_over_mavlink(tmp_path):
    proc, estimates = fly_companion(tmp_path, INSTANCE, FLIGHT + "mode: torque\n")
    figures = check_estimates(proc, estimates, inertia_tolerance=0.05)  # the issue: 5 %
    # The run directory: a standard .tlog that pymavlink reads back, and the controller CSV.
    tlog = mavutil.mavlink_connection(str(tmp_path / "run" / "flight.tlog"))
    counts = {}
    while (msg := tlog.recv_match()) is not None:
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    assert counts.get("SET_ACTUATOR_CONTROL_TARGET", 0) > 45 * 250 * 0.9
    assert counts.get("ATTITUDE_QUATERNION", 0) > 45 * 250 * 0.9
    assert counts.get("NAMED_VALUE_FLOAT", 0) > 100 and counts.get("COMMAND_ACK", 0) >= 4
    rows = (tmp_path / "run" / "controller.csv").read_text().splitlines()
    assert rows[0].startswith("t_s,phase") and len(rows) > 45 * 250 * 0.9
    saved = pickle.loads((tmp_path / "run" / "estimates.pkl").read_bytes())  # --warm-start
    assert saved["kind"] == "icl" and abs(saved["state"].theta_m / (1.25 * TRUE_MASS) - 1) < 0.005
    report("PX4 torque mode", *figures)


def test_px4_rate_mode_learns_mass_and_inertia_from_motor_outputs(tmp_path):
    proc, estimates = fly_companion(tmp_path, INSTANCE + 2, FLIGHT + "mode: rate\n")
    # Rate mode: the inertia comes from moments rebuilt from ACTUATOR_OUTPUT_STATUS; the
    # issue sets no bound for it, the 5 % of torque mode is checked as well.
    figures = check_estimates(proc, estimates, inertia_tolerance=0.05)
    tlog = mavutil.mavlink_connection(str(tmp_path / "run" / "flight.tlog"))
    kinds = set()
    while (msg := tlog.recv_match()) is not None:
        kinds.add(msg.get_type())
    assert "SET_ATTITUDE_TARGET" in kinds and "SET_ACTUATOR_CONTROL_TARGET" not in kinds
    report("PX4 rate mode", *figures)


def test_ardupilot_guided_rate_mode_learns_mass_and_inertia(tmp_path):
    proc, estimates = fly_companion(tmp_path, INSTANCE + 3, FLIGHT + "mode: rate\n",
                                    ("--personality", "ardupilot", "--param", "GUID_OPTIONS=8"),
                                    ("--autopilot", "ardupilot"))
    figures = check_estimates(proc, estimates, inertia_tolerance=0.05)
    assert "checking -> idle" in proc.stderr and "guided -> arming" in proc.stderr
    report("ArduPilot GUIDED rate mode", *figures)


OFF_CENTRE_PAYLOAD = {"mass": 0.58, "offset": [0.03, -0.02, 0.03]}  # tools/reproduce/payload.py
COM_AFTER_M = (0.58 * 0.03 / 1.74, 0.58 * -0.02 / 1.74)  # the centre of mass it moves to
COM_TOLERANCE_M = 0.005  # issue 11
RMSE_AFTER_M = 0.03  # issue 11: tracking 10-20 s after the payload, rate mode


def test_rate_mode_learns_an_off_centre_payload_and_its_centre_of_mass(tmp_path):
    """Issue 11 through the daemon: +50 % at (0.03, -0.02, 0.03) m at t = 35 s, rate mode, ICL
    from the wrong belief, the seed's waypoint loop with yaw motion; EST_COMX/EST_COMY read
    on the ground-station port."""
    scenario = SITL_SCENARIO.replace(f"{{mass: {0.25 * TRUE_MASS}}}", str(OFF_CENTRE_PAYLOAD))
    flight = ("airframe: seed000-quad\nmode: rate\n"
              "controller: {type: icl, belief: {mass: 0.812, inertia: [0.0195, 0.0091, 0.012]}}\n"
              "trajectory: {type: waypoints, segment_s: 2.5, repeat: 7, yaw_amplitude_deg: 30,"
              " yaw_period_s: 4, points: [[0, 0, -2.5], [0.6, -0.6, -2.5], [0, 0.6, -2.5],"
              " [-0.6, -0.6, -2.5], [0, 0, -2.5]]}\n"
              "duration_s: 60\non_complete: hold\n")
    proc, estimates = fly_companion(tmp_path, INSTANCE + 15, flight, sitl_scenario=scenario)
    assert proc.returncode == 0, proc.stderr
    com = {name: [(t, v) for t, n, v in estimates if n == name and t >= PAYLOAD_T_S + 10]
           for name in ("EST_COMX", "EST_COMY")}
    assert all(len(series) > 50 for series in com.values())  # 10 Hz on the ground station
    worst = [max(abs(v - truth) for _, v in com[name])
             for name, truth in zip(("EST_COMX", "EST_COMY"), COM_AFTER_M)]
    assert max(worst) <= COM_TOLERANCE_M
    rows = [line.split(",") for line in
            (tmp_path / "run" / "controller.csv").read_text().splitlines()[1:]]
    errors = np.array([float(r[8]) for r in rows
                       if PAYLOAD_T_S + 10 <= float(r[0]) < PAYLOAD_T_S + 20 and r[1] == "fly"])
    rmse = float(np.sqrt(np.mean(errors ** 2)))
    assert len(errors) > 9 * 250 and rmse <= RMSE_AFTER_M
    print(f"off-centre payload, rate mode: EST_COM within {np.round(np.array(worst) * 1000, 2)}"
          f" mm 10 s after and later; tracking RMSE 10-20 s after {rmse * 100:.2f} cm")


@pytest.mark.parametrize("offset, kind, mode", [(12, "geometric", "rate"), (13, "mrac", "torque"),
                                               (14, "backstepping", "torque"),
                                               (17, "icl", "attitude")])
def test_every_controller_flies_through_the_daemon(tmp_path, offset, kind, mode):
    """The other controllers from their correct beliefs (no payload before t = 35 s)."""
    flight = (f"airframe: seed000-quad\nmode: {mode}\ncontroller: {{type: {kind}}}\n"
              "trajectory: {type: figure8, center: [0, 0, -2.5], size: [1.2, 0.6], "
              "period_s: 8}\nduration_s: 20\non_complete: hold\n")
    proc, estimates = fly_companion(tmp_path, INSTANCE + offset, flight)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["completed"] and summary["tracking_rmse_m"] < CONTROLLER_RMSE_M
    names = {name for _, name, _ in estimates}
    if kind == "mrac":
        assert "EST_MASS" in names
    if kind == "backstepping":
        assert {"EST_FDN", "EST_FDE", "EST_FDD"} <= names
    print(f"{kind} ({mode} mode): tracking RMSE {summary['tracking_rmse_m'] * 100:.1f} cm")


def test_ardupilot_without_thrust_bit_is_refused(tmp_path):
    (tmp_path / "flight.yaml").write_text(FLIGHT + "mode: rate\n")
    status, last, armed = refused_flight(
        INSTANCE + 4, tmp_path / "flight.yaml", tmp_path / "run",
        ("--personality", "ardupilot", "--airframe", "seed000-quad"),
        ("--autopilot", "ardupilot"))
    assert status == 2
    assert last.startswith("companion: refused: GUID_OPTIONS = 0: bit 3")
    assert not armed  # never armed


def px4_mode(gcs):
    hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0)
    return None if hb is None else ((hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF)


@contextlib.contextmanager
def long_offboard_flight(tmp_path, instance):
    """A served vehicle and a companion flying a 600 s plan; yields (process, ground-station
    link) once the vehicle is in OFFBOARD."""
    (tmp_path / "sitl.yaml").write_text(SITL_SCENARIO)
    (tmp_path / "flight.yaml").write_text(FLIGHT.replace("duration_s: 45", "duration_s: 600"))
    with sitl(instance, 4.0, "--lockstep", "--scenario", str(tmp_path / "sitl.yaml")):
        gcs = pymavlink_link(GCS_PEER + instance)
        proc = subprocess.Popen([sys.executable, "-m", "companion", "run", "--connect",
                                 f"udpin://127.0.0.1:{OFFBOARD_PEER + instance}", "--config",
                                 str(tmp_path / "flight.yaml"), "--run-dir", str(tmp_path / "run")],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and px4_mode(gcs) != (6, 0):
                pass
            assert px4_mode(gcs) == (6, 0)  # OFFBOARD
            yield proc, gcs
        finally:
            if proc.poll() is None:
                proc.kill()
            gcs.close()


def test_sigint_hands_the_vehicle_back_to_hold_and_closes_the_logs(tmp_path):
    with long_offboard_flight(tmp_path, INSTANCE + 1) as (proc, gcs):
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
        modes = [px4_mode(gcs) for _ in range(3)]
    assert proc.returncode == 1  # the flight was aborted, and said so
    assert json.loads(out.strip().splitlines()[-1])["completed"] is False
    assert (4, 3) in modes  # the vehicle is in Hold...
    assert "stop requested" in err
    tlog = mavutil.mavlink_connection(str(tmp_path / "run" / "flight.tlog"))
    n, hold_commanded = 0, False
    while (msg := tlog.recv_match()) is not None:
        n += 1
        if msg.get_type() == "COMMAND_LONG" and msg.command == 176 and msg.param2 == 4:
            hold_commanded = msg.param3 == 3
    assert hold_commanded  # ...because the companion asked for it on its way out
    assert n > 1000  # written and closed: readable to the end


def test_killed_companion_leaves_the_vehicle_to_its_offboard_loss_failsafe(tmp_path):
    with long_offboard_flight(tmp_path, INSTANCE + 5) as (proc, gcs):
        proc.kill()  # no chance to hand back: the autopilot must notice on its own
        proc.communicate()
        texts, modes = [], []
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and (4, 3) not in modes:
            msg = gcs.recv_match(type=["STATUSTEXT", "HEARTBEAT"], blocking=True, timeout=1)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
            else:
                modes.append(((msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF))
    assert "Offboard lost: holding" in texts and (4, 3) in modes


IDENTIFY_T_MAX_REL = 0.02  # the plant's 4 k_f w_max² = 22.752 N (seed000-quad)
IDENTIFY_LAG_S = 0.005  # the plant's 20 ms motors: two steps of the fit's 2.5 ms grid (17.5 ms)
IDENTIFY_EXPO = 0.05  # the emulated autopilot linearises its thrust: expo 0


def test_identify_fits_the_thrust_curve_and_motor_lag_of_a_sitl_flight(tmp_path):
    """A rate-mode flight of known mass with climbs and descents, then `companion identify`
    on its run directory: the plant's true maximum thrust and motor time constant."""
    scenario = SITL_SCENARIO.split("events:")[0] + "duration_s: 100\n"
    flight = ("airframe: seed000-quad\nmode: rate\ncontroller: {type: geometric}\n"
              "trajectory: {type: waypoints, segment_s: 2.0, repeat: 4, points: [[0, 0, -2.5],"
              " [0, 0, -4.5], [0.5, 0, -2.0], [0, 0, -5.0], [0, 0, -2.5]]}\non_complete: hold\n")
    proc, _ = fly_companion(tmp_path, INSTANCE + 16, flight, sitl_scenario=scenario)
    assert proc.returncode == 0, proc.stderr
    result = subprocess.run([sys.executable, "-m", "companion", "identify", str(tmp_path / "run"),
                             "--mass", str(TRUE_MASS), "--config", str(tmp_path / "flight.yaml"),
                             "--json"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    fit = json.loads(result.stdout)
    assert fit["max_thrust_n"] == pytest.approx(22.752, rel=IDENTIFY_T_MAX_REL)
    assert abs(fit["time_constant_s"] - 0.02) <= IDENTIFY_LAG_S
    assert fit["expo"] <= IDENTIFY_EXPO and fit["lag_source"] == "motor outputs"
    print(f"identify: T_max {fit['max_thrust_n']:.3f} N (truth 22.752), expo {fit['expo']:.3f}, "
          f"tau {fit['time_constant_s'] * 1e3:.1f} ms (truth 20), {fit['windows']} windows")


WARM_START_MASS_REL = 0.05  # learnt, against a belief 30 % light
CRASH_LOSS_S = 1.0  # the run log is flushed once a wall second: at most this is lost...
FLUSH_SLACK_S = 0.3  # ...plus the scheduling of the flush and of the kill itself


def test_a_companion_killed_mid_flight_leaves_readable_logs_and_its_estimates(tmp_path):
    """SIGKILL mid-flight: flight.tlog reads to its last whole frame, controller.csv to its
    last whole row, both within a second of the kill; estimates.pkl (saved every
    SAVE_EVERY_S of flight) warm-starts a new service with what was learnt."""
    run = tmp_path / "run"
    with long_offboard_flight(tmp_path, 77) as (proc, gcs):
        # Killed once the mass is learnt (streamed within the warm start's bound below) and
        # estimates.pkl has been saved since.
        wait_message(gcs, "NAMED_VALUE_FLOAT", lambda m: m.name == "EST_MASS"
                     and abs(m.value / TRUE_MASS - 1) < WARM_START_MASS_REL, "the mass learnt",
                     timeout_s=120)
        learnt_at = time.time()
        saved = run / "estimates.pkl"
        deadline = time.monotonic() + 120
        while not (saved.exists() and saved.stat().st_mtime > learnt_at):
            assert time.monotonic() < deadline and proc.poll() is None, "estimates.pkl not saved"
            time.sleep(0.05)
        killed_at = time.time()
        proc.kill()
        proc.communicate()
    tlog = mavutil.mavlink_connection(str(run / "flight.tlog"))
    attitude_wall = {}  # vehicle time (ms) of each received state → wall time logged
    last_wall, n = 0.0, 0
    while (msg := tlog.recv_match()) is not None:
        n += 1
        last_wall = msg._timestamp
        if msg.get_type() == "ATTITUDE_QUATERNION":
            attitude_wall[msg.time_boot_ms] = msg._timestamp
    assert n > 1000 and killed_at - last_wall <= CRASH_LOSS_S + FLUSH_SLACK_S
    lines = (run / "controller.csv").read_text().split("\n")
    header, rows = lines[0].split(","), [line.split(",") for line in lines[1:-1]]
    assert all(len(r) == len(header) for r in rows)  # every whole row parses; a torn one
    last_t_ms = int(round(float(rows[-1][0]) * 1000))  # can only be the unterminated last
    # The wall time of that row's state, from the tlog (a state past the tlog's end came
    # after its last frame: the tlog's bound then covers it).
    row_wall = (attitude_wall[last_t_ms] if last_t_ms <= max(attitude_wall) else last_wall)
    assert killed_at - row_wall <= CRASH_LOSS_S + FLUSH_SLACK_S

    flight = load_config(tmp_path / "flight.yaml")
    service = CompanionService(FakeLink(), flight_config_from_mapping(flight, "flight"), "px4")
    service.load_state(run / "estimates.pkl")  # what --warm-start does
    mass = service.controller.estimates().mass_kg
    assert abs(mass / TRUE_MASS - 1) < WARM_START_MASS_REL  # learnt (the belief: 30 % light)
