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
