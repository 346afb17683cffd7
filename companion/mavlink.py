"""The one place that configures pymavlink: MAVLink 2, the common dialect, a codec per link.

``MAVLINK20`` must be set before pymavlink is first imported; importing MAVLink through this
module guarantees it. pymavlink is used as a codec only (``parse_buffer``, ``pack``); sockets
belong to the project's asyncio transports.
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

MAV_TYPE_QUADROTOR = mavlink.MAV_TYPE_QUADROTOR
MAV_AUTOPILOT_PX4 = mavlink.MAV_AUTOPILOT_PX4


def codec(system_id: int, component_id: int) -> mavlink.MAVLink:
    """A MAVLink 2 encoder/decoder that never raises on bad bytes (they become BAD_DATA)."""
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.robust_parsing = True
    return mav


def encode(mav: mavlink.MAVLink, message) -> bytes:
    """Serialise ``message`` with ``mav``'s identity and sequence number (signed if set up)."""
    if mav.signing.sign_outgoing:
        # MAVLink 2 wants the signature's timestamp near the time of day, not only rising:
        # pymavlink adds one tick (10 µs) per message, which falls behind the clock at any
        # rate below 100 kHz, and a peer that restarts rejects a stream a minute behind.
        mav.signing.timestamp = max(mav.signing.timestamp, signing_timestamp())
    data = message.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


def drop_partial_frame(mav: mavlink.MAVLink) -> bool:
    """Forget bytes of an unfinished frame; returns whether there were any.

    Over UDP a datagram carries whole frames, so leftovers at a datagram's end are the remains
    of a bad frame: parsed on with the next datagram they would swallow its first good one.
    The codec's identity, sequence number and signing state are kept.
    """
    if not mav.buf_len():
        return False
    mav.buf, mav.buf_index = bytearray(), 0
    mav.expected_length = mavlink.HEADER_LEN_V1 + 2
    return True


def decode_frames(mav: mavlink.MAVLink, data: bytes, datagram: bool,
                  limit: int | None = None) -> tuple[list, int, int]:
    """The good messages in received bytes, and how many frames were dropped as bad and as
    failing their signature: the one decoder of both ends (the daemon's link, the served
    vehicle's). ``datagram``: the bytes are whole frames (UDP), so an earlier datagram's
    unfinished frame is dropped first (:func:`drop_partial_frame`), and after garbage the
    parser starts clean. ``limit``: at most that many frames are looked at."""
    bad = signature = 0
    if datagram and drop_partial_frame(mav):
        bad += 1
    try:
        messages = mav.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on garbage
        if datagram:
            drop_partial_frame(mav)
        return [], bad + 1, signature
    good = []
    for msg in messages[:limit]:
        if msg.get_type() == "BAD_DATA":
            if "signature" in str(getattr(msg, "reason", "")):
                signature += 1
            else:
                bad += 1
            continue
        good.append(msg)
    return good, bad, signature


# -- MAVLink 2 signing ---------------------------------------------------------------------
SIGNING_EPOCH_S = 1420070400  # 2015-01-01T00:00:00Z; signature timestamps count 10 µs from it


def signing_timestamp() -> int:
    return int((time.time() - SIGNING_EPOCH_S) * 100000)


def signing_key_from_file(path) -> bytes:
    """32 raw bytes, or a passphrase hashed with SHA-256 as MAVProxy does (``signing setup
    PASSPHRASE``); a one-line ValueError for a file that cannot be read or is empty."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ValueError(f"--signing-key {path}: cannot read: {exc.strerror}") from None
    if len(data) == 32:
        return data
    if not data.strip():
        raise ValueError(f"--signing-key {path}: empty (32 bytes or a passphrase)")
    return hashlib.sha256(data.strip()).digest()


def enable_signing(mav: mavlink.MAVLink, key: bytes, link_id: int, allow_unsigned=None) -> None:
    """Sign everything ``mav`` sends with ``key`` on ``link_id``; accept only packets signed
    with it, except those ``allow_unsigned(mav, msg_id)`` lets through. Replays (a timestamp
    not newer than the last of that stream) are rejected.

    The signature is checked before the replay bookkeeping: pymavlink's own check stores a
    packet's timestamp before comparing signatures, so one forged packet with a timestamp in
    the future would make every genuine packet after it look replayed."""
    if len(key) != 32:
        raise ValueError("signing key must be 32 bytes")
    s = mav.signing
    s.secret_key = key
    s.sign_outgoing = True
    s.link_id = link_id
    s.timestamp = signing_timestamp()
    s.allow_unsigned_callback = allow_unsigned
    mav.check_signature = lambda msgbuf, src_system, src_component: _check_signature(
        mav, msgbuf, src_system, src_component)


def _check_signature(mav: mavlink.MAVLink, msgbuf, src_system: int, src_component: int) -> bool:
    s = mav.signing
    h = hashlib.sha256()
    h.update(s.secret_key)
    h.update(msgbuf[:-6])
    if h.digest()[:6] != bytes(msgbuf[-6:]):
        return False
    tlow, thigh = mav.mav_sign_unpacker.unpack(msgbuf[-12:-6])
    timestamp = tlow + (thigh << 32)
    stream = (msgbuf[-13], src_system, src_component)
    last = s.stream_timestamps.get(stream)
    if last is not None and timestamp <= last:
        return False  # replayed
    if last is None and timestamp + 6_000_000 < s.timestamp:  # a new stream a minute old
        return False
    s.stream_timestamps[stream] = timestamp
    s.timestamp = max(s.timestamp, timestamp)
    return True
