"""The estimates going out: NAMED_VALUE_FLOAT to the vehicle (forwarded to ground stations),
events to the local API's subscribers, at ``estimate_rate_hz`` of vehicle time.

Names: EST_MASS (kg), EST_JXX/JYY/JZZ (kg m²), EST_EXCIT (λ_min of the inertia's history
stack), EST_COMX/EST_COMY (centre of mass, m, FRD, from the rotor-plane centre),
EST_FDN/FDE/FDD (backstepping's disturbance force, N, NED), and the 1-sigma spreads of the
mass and inertia where the controller determines them (EST_M_SD, EST_JXX_SD/JYY_SD/JZZ_SD:
:attr:`~companion.types.Estimates.mass_sd_kg`; not sent while undetermined, so a ground
station that sees an estimate without its spread knows it is still a guess). Which data the estimates learn
from (reported motor outputs, the commanded wrench, or the thrust only) is logged when it
changes.
"""

from __future__ import annotations

import asyncio
import logging
import math

from companion.mavlink import mavlink
from companion.types import Estimates

log = logging.getLogger(__name__)

WRENCH_SOURCES = {"reported": "the reported motor outputs",
                  "commanded": "the commanded wrench through the motor model (no motor "
                               "outputs reported)",
                  "none": "the thrust only (no motor outputs reported in rate mode: inertia "
                          "learning holds)"}


def estimates_dict(est: Estimates | None) -> dict | None:
    """The estimates as the API and ``mission fly`` give them (JSON-ready)."""
    if est is None:
        return None

    def listed(v):
        return None if v is None else [float(x) for x in v]

    return {"mass_kg": est.mass_kg, "inertia_kg_m2": listed(est.inertia_kg_m2),
            "excitation_inertia": est.excitation_inertia, "excitation_mass": est.excitation_mass,
            "disturbance_force_ned_n": listed(est.disturbance_force_ned_n),
            "com_offset_xy_frd_m": listed(est.com_offset_xy_frd_m),
            "inertia_products_kg_m2": listed(est.inertia_products_kg_m2),
            "wrench_source": est.wrench_source,
            "mass_sd_kg": est.mass_sd_kg, "inertia_sd_kg_m2": listed(est.inertia_sd_kg_m2)}


class EstimatePublisher:
    def __init__(self, link, controller, rate_hz: float) -> None:
        self.link = link
        self.controller = controller
        self.period_s = 1.0 / rate_hz
        self.subscribers: list[asyncio.Queue] = []
        self._next = 0.0
        self._wrench_source: str | None = None

    def publish(self, t: float, phase: str, tracking_error_m: float) -> None:
        """At the vehicle time ``t`` of a state: send the estimates if one period has passed."""
        if t < self._next:  # every state passes here: decide before building anything
            return
        est = self.controller.estimates()
        if est is None:
            return
        self._next = t + self.period_s
        if est.wrench_source != self._wrench_source:
            log.info("estimates learn from %s", WRENCH_SOURCES.get(est.wrench_source,
                                                                  est.wrench_source))
            self._wrench_source = est.wrench_source
        ms = int(round(t * 1000))
        values = [("EST_MASS", est.mass_kg)]
        if est.inertia_kg_m2 is not None:
            values += [("EST_JXX", est.inertia_kg_m2[0]), ("EST_JYY", est.inertia_kg_m2[1]),
                       ("EST_JZZ", est.inertia_kg_m2[2])]
        if est.mass_sd_kg is not None:
            values.append(("EST_M_SD", est.mass_sd_kg))
        if est.inertia_sd_kg_m2 is not None:
            values += list(zip(("EST_JXX_SD", "EST_JYY_SD", "EST_JZZ_SD"), est.inertia_sd_kg_m2))
        if est.excitation_inertia is not None:
            values.append(("EST_EXCIT", est.excitation_inertia))
        if est.com_offset_xy_frd_m is not None:
            values += list(zip(("EST_COMX", "EST_COMY"), est.com_offset_xy_frd_m))
        if est.disturbance_force_ned_n is not None:
            values += list(zip(("EST_FDN", "EST_FDE", "EST_FDD"), est.disturbance_force_ned_n))
        for name, value in values:
            if value is not None:
                self.link.send(mavlink.MAVLink_named_value_float_message(ms, name.encode(),
                                                                         float(value)))
        if self.subscribers:
            event = {"t_s": t, "phase": phase, "estimates": estimates_dict(est),
                     "tracking_error_m": None if math.isnan(tracking_error_m)
                     else tracking_error_m}
            for queue in self.subscribers:
                if not queue.full():
                    queue.put_nowait(event)
