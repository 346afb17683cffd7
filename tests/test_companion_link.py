"""Connection URLs, the TCP and serial transports over real descriptors, and the companion
CLI's bad-input handling."""

from __future__ import annotations

import asyncio
import os
import select
import time

import pytest

from companion import cli
from companion.config import ConfigError
from companion.daemon.link import MavlinkLink, parse_url
from companion.mavlink import codec, encode, mavlink
from tests.sitl_server import OFFBOARD_PEER, worker_instance


@pytest.mark.parametrize("url, expected", [
    ("udpin://0.0.0.0:14540", ("udpin", "0.0.0.0", 14540)),
    ("udpin:127.0.0.1:14550", ("udpin", "127.0.0.1", 14550)),  # pymavlink's spelling
    ("udpout://192.0.2.1:14550", ("udpout", "192.0.2.1", 14550)),
    ("udpin://:14540", ("udpin", "0.0.0.0", 14540)),
    ("tcp://127.0.0.1:5760", ("tcp", "127.0.0.1", 5760)),
    ("serial:///dev/ttyAMA0:921600", ("serial", "/dev/ttyAMA0", 921600)),
    ("serial:/dev/ttyUSB0", ("serial", "/dev/ttyUSB0", 57600)),
])
def test_urls_in_both_spellings(url, expected):
    assert parse_url(url) == expected


@pytest.mark.parametrize("url", ["tcp://:5760", "udpin://host", "udp://x:1", "udpin://h:70000",
                                 "", "serial:///dev/ttyS0:12"])
def test_bad_urls_are_one_line_config_errors(url):
    with pytest.raises(ConfigError) as info:
        parse_url(url)
    assert "\n" not in str(info.value) and "--connect" in str(info.value)


def heartbeat_bytes(mav):
    return encode(mav, mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))


def test_tcp_link_receives_sends_and_reconnects_after_the_server_drops():
    async def scenario():
        vehicle = codec(1, 1)
        received = asyncio.Queue()

        async def serve(reader, writer):
            writer.write(heartbeat_bytes(vehicle))
            await writer.drain()
            received.put_nowait(await reader.read(1000))
            writer.close()  # the autopilot goes away

        server = await asyncio.start_server(serve, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        link = MavlinkLink(f"tcp://127.0.0.1:{port}", 1, 191)
        await link.open()
        try:
            for _ in range(2):  # the first connection and the one after the drop
                msg = await asyncio.wait_for(link.queue.get(), 5)
                assert msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 1
                link.send(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
                data = await asyncio.wait_for(received.get(), 5)
                parsed = codec(255, 0).parse_buffer(data)
                assert parsed[0].get_type() == "HEARTBEAT" and parsed[0].get_srcComponent() == 191
        finally:
            link.close()
            server.close()

    asyncio.run(scenario())


def test_serial_link_over_a_pseudo_terminal():
    master, slave = os.openpty()

    async def scenario():
        link = MavlinkLink(f"serial://{os.ttyname(slave)}:115200", 1, 191)
        await link.open()
        try:
            data = heartbeat_bytes(codec(1, 1))
            os.write(master, data[:5])  # a UART delivers frames in pieces
            os.write(master, data[5:] + b"\x00garbage\xfe")
            msg = await asyncio.wait_for(link.queue.get(), 5)
            assert msg.get_type() == "HEARTBEAT"
            link.send(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
            reader, out = codec(255, 0), []
            deadline = time.monotonic() + 5.0
            while not out:  # until the frame has come through the pseudo-terminal
                assert time.monotonic() < deadline, "nothing written to the serial port"
                if select.select([master], [], [], 0)[0]:
                    out = reader.parse_buffer(os.read(master, 1000)) or []
                else:
                    await asyncio.sleep(0.01)
            assert out[0].get_type() == "HEARTBEAT" and out[0].get_srcComponent() == 191
        finally:
            link.close()

    try:
        asyncio.run(scenario())
    finally:
        os.close(master)
        os.close(slave)


def test_a_missing_serial_device_is_a_one_line_error():
    async def scenario():
        await MavlinkLink("serial:///dev/does-not-exist:57600", 1, 191).open()

    with pytest.raises(ConfigError, match="cannot open"):
        asyncio.run(scenario())


def test_run_with_a_bad_config_exits_2(tmp_path, capsys):
    bad = tmp_path / "flight.yaml"
    bad.write_text("airframe: seed000-quad\ncontroller: {type: icl}\n"
                   "trajectory: {type: hover, position: [0, 0, -2]}\n")
    assert cli.main(["run", "--connect", "udpin://127.0.0.1:14599", "--config", str(bad)]) == 2
    assert "duration_s: missing" in capsys.readouterr().err
    good = tmp_path / "good.yaml"
    good.write_text("airframe: seed000-quad\ntrajectory: {type: hover, position: [0, 0, -2]}\n"
                    "duration_s: 5\n")
    assert cli.main(["run", "--connect", "udp://x:1", "--config", str(good)]) == 2
    assert "--connect" in capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    ("mode: torque\ncontroller: {type: mrac}\nthrust_curve: {expo: 2}\n", "thrust_curve.expo"),
    ("mode: rate\ncontroller: {type: backstepping}\n", "mode: rate mode flies"),
    ("limits: {thrust_min: 0.9, thrust_max: 0.5}\n", "limits.thrust_max"),
    ("geofence: {type: box, low: [0, 0, 0], high: [1, 1, -1]}\n", "geofence.high"),
    ("failsafe: {on_stop: panic}\n", "failsafe.on_stop"),
])
def test_each_bad_setting_names_its_key(tmp_path, capsys, extra, message):
    path = tmp_path / "flight.yaml"
    path.write_text("airframe: seed000-quad\ntrajectory: {type: hover, position: [0, 0, -2]}\n"
                    "duration_s: 5\n" + extra)
    assert cli.main(["run", "--connect", "udpin://127.0.0.1:14599", "--config", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


def test_torque_mode_on_ardupilot_is_refused_at_start(tmp_path, capsys):
    path = tmp_path / "flight.toml"
    path.write_text('airframe = "seed000-quad"\nmode = "torque"\nduration_s = 5\n'
                    '[trajectory]\ntype = "hover"\nposition = [0, 0, -2]\n')
    assert cli.main(["run", "--connect", "udpin://127.0.0.1:14599", "--config", str(path),
                     "--autopilot", "ardupilot"]) == 2
    assert "ardupilot takes no torque setpoints" in capsys.readouterr().err


def test_bad_trajectory_and_warm_start_files_exit_2(tmp_path, capsys):
    good = tmp_path / "flight.toml"
    good.write_text('airframe = "seed000-quad"\n')
    (tmp_path / "t.yaml").write_text("type: figure8\ncenter: [0, 0]\nsize: [1, 1]\nperiod_s: 8\n")
    assert cli.main(["run", "--connect", "udpin://127.0.0.1:14599", "--config", str(good),
                     "--trajectory", str(tmp_path / "t.yaml"), "--duration", "5"]) == 2
    assert "t.yaml: center" in capsys.readouterr().err
    (tmp_path / "h.yaml").write_text("type: hover\nposition: [0, 0, -2]\n")
    (tmp_path / "bad.pkl").write_bytes(b"\x80\x04junk")
    assert cli.main(["run", "--connect", "udpin://127.0.0.1:14599", "--config", str(good),
                     "--trajectory", str(tmp_path / "h.yaml"), "--duration", "5",
                     "--warm-start", str(tmp_path / "bad.pkl")]) == 2
    assert "--warm-start" in capsys.readouterr().err


def test_udp_link_counts_garbage_and_keeps_the_good_frames():
    async def scenario():
        port = OFFBOARD_PEER + worker_instance(38)
        link = MavlinkLink(f"udpin://127.0.0.1:{port}", 1, 191)
        await link.open()
        loop = asyncio.get_running_loop()
        sender, _ = await loop.create_datagram_endpoint(asyncio.DatagramProtocol,
                                                        remote_addr=("127.0.0.1", port))
        good = heartbeat_bytes(codec(1, 1))
        bad_crc = bytearray(good)
        bad_crc[-1] ^= 0xFF
        noise = bytes((i * 37 + 11) % 256 for i in range(300))  # fixed: no chance frames
        for data in (b"\xfd\x09garbage", bytes(bad_crc), noise, good):
            sender.sendto(data)
        try:
            kinds = []
            while "HEARTBEAT" not in kinds:
                kinds.append((await asyncio.wait_for(link.queue.get(), 5)).get_type())
            # Noise can look like frames of ids pymavlink does not know (it cannot check their
            # CRC): they pass as UNKNOWN_n, which the service ignores. Nothing else gets in.
            assert all(k.startswith("UNKNOWN_") for k in kinds[:-1])
            assert link.bad_frames >= 2
        finally:
            sender.close()
            link.close()

    asyncio.run(scenario())
