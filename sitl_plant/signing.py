"""MAVLink 2 signing of the served vehicle's links: one key, a rule per link."""

from __future__ import annotations

from companion.mavlink import enable_signing, mavlink, signing_key_from_file

# Unsigned messages a signing vehicle still takes on the ground-station link when allowed
# ("telemetry" policy): reading, never commanding. MAVSDK cannot sign.
UNSIGNED_TELEMETRY = {mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_PING,
                      mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
                      mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
                      mavlink.MAVLINK_MSG_ID_REQUEST_DATA_STREAM, mavlink.MAVLINK_MSG_ID_TIMESYNC,
                      mavlink.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL}


class SigningPolicy:
    """MAVLink 2 signing (pymavlink's ``MAVLinkSigning``) with one key and a per-link rule.

    The vehicle signs everything it sends. On the offboard link only HEARTBEAT may arrive
    unsigned; on the ground-station link ``gcs_unsigned`` chooses: ``none``, ``telemetry``
    (heartbeats, parameter reads, stream requests) or ``all``. Unsigned, forged (wrong key)
    and replayed (timestamp not newer) packets are dropped and counted.
    """

    def __init__(self, key: bytes, gcs_unsigned: str = "telemetry") -> None:
        if len(key) != 32:
            raise ValueError("signing key must be 32 bytes")
        if gcs_unsigned not in ("none", "telemetry", "all"):
            raise ValueError(f"gcs_unsigned must be none, telemetry or all, got {gcs_unsigned!r}")
        self.key = key
        self.gcs_unsigned = gcs_unsigned

    key_from_file = staticmethod(signing_key_from_file)

    def apply(self, mav, link_name: str) -> None:
        if link_name == "offboard":
            allow = lambda m, msg_id: msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT  # noqa: E731
        elif self.gcs_unsigned == "all":
            allow = lambda m, msg_id: True  # noqa: E731
        elif self.gcs_unsigned == "telemetry":
            allow = lambda m, msg_id: msg_id in UNSIGNED_TELEMETRY  # noqa: E731
        else:
            allow = None
        enable_signing(mav, self.key, 0 if link_name == "offboard" else 1, allow)
