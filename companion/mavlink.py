"""The one place that configures pymavlink: MAVLink 2, the common dialect, a codec per link.

``MAVLINK20`` must be set before pymavlink is first imported; importing MAVLink through this
module guarantees it. pymavlink is used as a codec only (``parse_buffer``, ``pack``); sockets
belong to the project's asyncio transports.
"""

from __future__ import annotations

import os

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
