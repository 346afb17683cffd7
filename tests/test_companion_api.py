"""The daemon's local control API and its behaviour across a lost link, against the SITL
plant: a script drives ``companion run --serve`` over its Unix socket (or loopback TCP with a
token), the way the mission CLI will."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from contextlib import contextmanager

from mission.api_client import ApiClient, ApiError
from tests.sitl_server import (GCS_PEER, OFFBOARD_PEER, drain, pymavlink_link, sitl,
                               wait_message, worker_instance)

FLIGHT = """
airframe: seed000-quad
mode: rate
controller: {type: icl, belief: {mass: 1.0}}
on_complete: land
"""
FIGURE8 = {"type": "figure8", "center": [0, 0, -2.5], "size": [1.2, 0.6], "period_s": 8}


def wait_for(client, predicate, timeout_s, what):
    """The status once ``predicate`` holds for it (polled; the daemon answers at once)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        status = client.status()
        if predicate(status):
            return status
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}; last status {status}")


@contextmanager
def daemon(tmp_path, instance, *api_args):
    (tmp_path / "flight.yaml").write_text(FLIGHT)
    proc = subprocess.Popen([sys.executable, "-m", "companion", "run", "--serve", "--connect",
                             f"udpin://127.0.0.1:{OFFBOARD_PEER + instance}", "--config",
                             str(tmp_path / "flight.yaml"), "--run-dir", str(tmp_path / "run"),
                             *api_args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        proc.out, proc.err = proc.communicate(timeout=20)


def wait_for_path(path, timeout_s=180.0):  # the API listens after the warm-up (cold: long)
    deadline = time.monotonic() + timeout_s
    while not os.path.exists(path):
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def px4_mode(gcs):
    """(main mode, sub mode, armed) from the next HEARTBEAT after the queued ones."""
    drain(gcs)
    hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
    return (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF, bool(hb.base_mode & 128)


def test_api_flies_pauses_resumes_and_lands_over_a_0600_unix_socket(tmp_path):
    instance = worker_instance(4)
    sock_path = str(tmp_path / "api.sock")
    with sitl(instance, 4.0, "--lockstep", "--airframe", "seed000-quad"), \
            daemon(tmp_path, instance, "--api", f"unix:{sock_path}") as proc:
        wait_for_path(sock_path)
        assert stat.S_IMODE(os.stat(sock_path).st_mode) == 0o600  # owner only
        api, events = (ApiClient(f"unix:{sock_path}", 10.0) for _ in range(2))
        gcs = pymavlink_link(GCS_PEER + instance)
        try:
            wait_for(api, lambda s: s["phase"] == "idle", 20, "the autopilot link")
            assert api.call("start") == {"ok": False, "error": "no trajectory loaded"}
            assert not api.call("load", trajectory={"type": "spiral"})["ok"]  # named error
            assert api.call("load", trajectory=FIGURE8, duration_s=20)["ok"]
            assert events.call("subscribe") == {"ok": True}
            assert api.call("start")["ok"]
            wait_for(api, lambda s: s["phase"] == "fly" and s["plan_elapsed_s"] > 4.0, 60,
                         "4 s of the figure-eight")
            assert api.call("pause")["ok"]
            paused = wait_for(api, lambda s: s["phase"] == "airborne", 10, "hold after pause")
            assert px4_mode(gcs)[:2] == (4, 3)  # the vehicle is in Hold
            elapsed = paused["plan_elapsed_s"]
            assert api.call("start")["ok"]
            resumed = wait_for(api, lambda s: s["phase"] == "fly", 20, "the flight resumed")
            assert resumed["plan_elapsed_s"] >= elapsed  # from where it paused, not from 0
            done = wait_for(api, lambda s: s["completed"] and s["phase"] == "idle", 90,
                                "the end of the trajectory and the landing")
            assert not done["armed"] and done["estimates"]["mass_kg"] > 0
            stream = [events.read() for _ in range(20)]
            assert all(e["event"] == "estimates" and e["estimates"]["mass_kg"] > 0 for e in stream)
            assert px4_mode(gcs)[2] is False  # landed and disarmed
        finally:
            for c in (api, events):
                c.close()
            gcs.close()
    assert proc.returncode == 0, proc.err
    assert not os.path.exists(sock_path)  # removed on exit


def test_tcp_api_requires_the_bearer_token(tmp_path):
    token = tmp_path / "token"
    token.write_text("s3cret-token-0123456789\n")
    port = 18999
    with daemon(tmp_path, worker_instance(0), "--api", f"tcp://127.0.0.1:{port}",
                "--api-token-file", str(token)):
        deadline = time.monotonic() + 20
        while True:
            try:
                bad = ApiClient(f"tcp://127.0.0.1:{port}", 10.0)
                break
            except ApiError:
                assert time.monotonic() < deadline
                time.sleep(0.1)
        assert bad.authenticate("wrong-token-wrong-token") == {"ok": False, "error": "bad token"}
        assert bad.read() is None  # closed
        bad.close()
        good = ApiClient(f"tcp://127.0.0.1:{port}", 10.0)
        assert good.authenticate("s3cret-token-0123456789") == {"ok": True}
        status = good.status()
        assert status["phase"] == "connect"  # no vehicle on that port
        assert good.call("takeoff") == {"ok": False, "error": "no autopilot link (phase connect)"}
        assert good.call("fly")["ok"] is False and "unknown cmd" in good.call("fly")["error"]
        good.close()


def test_link_loss_is_survived_and_control_is_not_resumed(tmp_path):
    instance = worker_instance(5)
    sock_path = str(tmp_path / "api.sock")
    with daemon(tmp_path, instance, "--api", f"unix:{sock_path}") as proc:
        with sitl(instance, 2.0, "--airframe", "seed000-quad") as plant:
            wait_for_path(sock_path)
            api = ApiClient(f"unix:{sock_path}", 10.0)
            wait_for(api, lambda s: s["phase"] == "idle", 20, "the autopilot link")
            api.call("load", trajectory=FIGURE8, duration_s=60)
            api.call("start")
            wait_for(api, lambda s: s["phase"] == "fly", 60, "offboard flight")
            plant.kill()  # the autopilot disappears mid-flight
            plant.wait()
            lost = wait_for(api, lambda s: s["phase"] == "lost", 10, "the link loss")
            assert lost["counters"]["link_losses"] == 1 and lost["goal"] is None
        with sitl(instance, 2.0, "--airframe", "seed000-quad"):  # ...and comes back
            gcs = pymavlink_link(GCS_PEER + instance)
            try:
                wait_for(api, lambda s: s["phase"] == "idle", 20, "the link back")
                drain(gcs)
                for _ in range(3):  # three new heartbeats of the vehicle: nothing may happen
                    wait_message(gcs, "HEARTBEAT", lambda m: m.get_srcComponent() == 1,
                                 "a vehicle heartbeat", 10.0)
                assert api.status()["phase"] == "idle"
                assert px4_mode(gcs)[2] is False  # never re-armed, never took off
            finally:
                gcs.close()
                api.close()
    assert proc.returncode == 0, proc.err
    assert "link lost" in proc.err and "not resuming control" in proc.err
