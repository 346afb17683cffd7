"""MAVLink 2 signing on the served vehicle: signed commands taken; unsigned, forged and
replayed ones rejected and counted; the ground-station link may read unsigned."""

from __future__ import annotations

import hashlib

from tests.sitl_server import (GCS_PEER, OFFBOARD_PEER, ack_for, drain, pymavlink_link, sitl,
                               worker_instance)

INSTANCE = worker_instance(8)
SYSID = 1 + INSTANCE
PASSPHRASE = b"adaptive-companion test key"
KEY = hashlib.sha256(PASSPHRASE).digest()


def sys_status_counters(conn):
    drain(conn)
    msg = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=3.0)
    return msg.errors_count1, msg.errors_count2


def test_signed_accepted_unsigned_forged_replayed_rejected(tmp_path):
    key_file = tmp_path / "key.txt"
    key_file.write_bytes(PASSPHRASE)
    with sitl(INSTANCE, 1.0, "--signing-key", str(key_file)):
        conn = pymavlink_link(OFFBOARD_PEER + INSTANCE)
        # Unsigned: rejected.
        conn.mav.command_long_send(SYSID, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
        assert ack_for(conn, 512) is None
        # Forged: signed with the wrong key.
        conn.setup_signing(hashlib.sha256(b"wrong").digest(), sign_outgoing=True)
        conn.mav.command_long_send(SYSID, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
        assert ack_for(conn, 512) is None
        # Signed with the right key: accepted, and the vehicle's replies verify.
        conn.setup_signing(KEY, sign_outgoing=True)
        msg = conn.mav.command_long_encode(SYSID, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        packet = msg.pack(conn.mav)
        conn.port.sendto(packet, ("127.0.0.1", 14580 + INSTANCE))
        ack = ack_for(conn, 400)
        assert ack is not None and ack.result == 0
        assert conn.mav.signing.goodsig_count > 0
        # Replayed: the same signed bytes again are dropped (timestamp not newer).
        conn.mav.command_long_send(SYSID, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)  # disarm, signed
        assert ack_for(conn, 400).result == 0
        conn.port.sendto(packet, ("127.0.0.1", 14580 + INSTANCE))  # the old "arm"
        assert ack_for(conn, 400) is None
        rejects, _ = sys_status_counters(conn)
        assert rejects >= 3  # unsigned + forged + replayed, visible in SYS_STATUS
        # The ground-station link reads unsigned (parameters) but cannot command unsigned.
        gcs = pymavlink_link(GCS_PEER + INSTANCE)
        gcs.mav.param_request_read_send(SYSID, 1, b"MIS_TAKEOFF_ALT", -1)
        assert gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=2.0) is not None
        gcs.mav.command_long_send(SYSID, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert ack_for(gcs, 400) is None
        conn.close()
        gcs.close()
