"""Outer-loop controllers behind one interface (:class:`~companion.control.base.Controller`).

``CONTROLLER_TYPES`` maps the ``controller.type`` of a scenario or daemon configuration to a
builder ``(belief, section, gyro_noisy) -> Controller`` that reads its own settings from the
configuration section (documented defaults for everything) and rejects unknown keys.
``gyro_noisy`` says whether the rate gyro is noisy, which turns seed 000's angular-velocity
observer on by default.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from companion.config import Section
from companion.control.backstepping import BacksteppingController, BacksteppingGains
from companion.control.base import Controller
from companion.control.geometric import GeometricController, GeometricGains
from companion.control.icl import MODELS, AdaptationGains, Bounds, ICLController
from companion.control.mrac import MracController, MracGains, lqr_position_gains
from companion.estimation.history import HistoryConfig
from companion.types import Airframe

DEFAULT_RATE_OBSERVER_GAIN = 0.2


def _gains(belief: Airframe, section: Section) -> GeometricGains:
    gains = section.section("gains")
    values = {key: gains.vector(key, 3, None, scalar_ok=True, min=0.0, min_exclusive=True)
              for key in ("kx", "kv", "kr", "komega")}
    gains.done()
    return GeometricGains.from_values(GeometricGains.scaled_for(belief), **values)


def _limits(section: Section) -> dict:
    return {"max_tilt_rad": math.radians(section.float("max_tilt_deg", 60.0, min=1.0, max=89.0)),
            "max_position_error_m": section.float("max_position_error_m", 1.0, min=0.0,
                                                  min_exclusive=True)}


def _geometric(belief: Airframe, section: Section, gyro_noisy: bool) -> Controller:
    controller = GeometricController(belief, _gains(belief, section), **_limits(section))
    section.done()
    return controller


def _adaptation(belief: Airframe, section: Section) -> AdaptationGains:
    d = AdaptationGains.scaled_for(belief)
    a = section.section("adaptation")
    out = AdaptationGains(
        gamma_m=a.float("gamma_m", d.gamma_m, min=0.0),
        gamma_j=a.vector("gamma_j", 3, d.gamma_j, scalar_ok=True, min=0.0),
        c1=a.float("c1", d.c1, min=0.0), c2=a.float("c2", d.c2, min=0.0),
        k_cl_m=a.float("k_cl_m", d.k_cl_m, min=0.0),
        k_cl_j=a.vector("k_cl_j", 3, d.k_cl_j, scalar_ok=True, min=0.0),
        model=a.str("model", d.model, choices=MODELS),
        rate_j=a.float("rate_j", d.rate_j, min=0.0, max=50.0),
        rate_m=a.float("rate_m", d.rate_m, min=0.0, max=50.0),
        disturbance=a.bool("disturbance", d.disturbance),
        follow_gains=a.bool("follow_gains", d.follow_gains),
        force_observer=a.bool("force_observer", d.force_observer))
    a.done()
    return out


def _history(section: Section) -> HistoryConfig:
    d = HistoryConfig()
    h = section.section("history")
    out = HistoryConfig(
        window_s=h.float("window_s", d.window_s, min=0.0, min_exclusive=True),
        regressor_filter_s=h.float("regressor_filter_s", d.regressor_filter_s, min=0.0),
        size=h.int("size", d.size, min=1, max=1000),
        selection=h.str("selection", d.selection, choices=("max_min_eig", "fifo")),
        max_age_s=h.float("max_age_s", d.max_age_s, min=0.0, min_exclusive=True),
        flush_ratio=h.float("flush_ratio", d.flush_ratio, min=1.0, min_exclusive=True),
        flush_min=h.float("flush_min", d.flush_min, min=0.0),
        flush_min_inertia=h.float("flush_min_inertia", d.flush_min_inertia, min=0.0),
        flush_windows=h.int("flush_windows", d.flush_windows, min=1, max=100),
        reject_outliers=h.bool("reject_outliers", d.reject_outliers),
        memory_s=h.float("memory_s", d.memory_s, min=0.0),
        memory_s_inertia=h.float("memory_s_inertia", d.memory_s_inertia, min=0.0))
    h.done()
    return out


def _bounds(belief: Airframe, section: Section) -> Bounds:
    d = Bounds.around(belief)
    b = section.section("bounds")
    mass = b.vector("mass", 2, list(d.mass_kg), min=0.0)
    out = Bounds((float(mass[0]), float(mass[1])),
                 b.vector("inertia_min", 3, d.inertia_min_kg_m2, min=0.0),
                 b.vector("inertia_max", 3, d.inertia_max_kg_m2, min=0.0),
                 b.float("com_offset_max_m", d.com_offset_max_m, min=0.0),
                 b.vector("damping_max", 3, d.damping_max_nm_s, min=0.0),
                 b.float("yaw_unit_tolerance", d.yaw_unit_tolerance, min=0.0, max=1.0))
    if not 0.0 < out.mass_kg[0] < out.mass_kg[1]:
        raise b.error("mass", f"expected 0 < min < max, got {mass.tolist()}")
    if not np.all((out.inertia_min_kg_m2 > 0.0) & (out.inertia_min_kg_m2 < out.inertia_max_kg_m2)):
        raise b.error("inertia_min", "expected 0 < inertia_min < inertia_max on every axis")
    b.done()
    return out


def _rate_observer(section: Section, gyro_noisy: bool) -> float | None:
    r = section.section("rate_observer")
    enabled = r.bool("enabled", gyro_noisy)
    gain = r.float("gain", DEFAULT_RATE_OBSERVER_GAIN, min=0.0, max=1.0, min_exclusive=True)
    r.done()
    return gain if enabled else None


def _icl_builder(variant: str) -> Callable[[Airframe, Section, bool], Controller]:
    def build(belief: Airframe, section: Section, gyro_noisy: bool) -> Controller:
        controller = ICLController(belief, _gains(belief, section), _adaptation(belief, section),
                                   _history(section), _bounds(belief, section),
                                   _rate_observer(section, gyro_noisy), variant,
                                   **_limits(section))
        section.done()
        return controller

    return build


def _mrac(belief: Airframe, section: Section, gyro_noisy: bool) -> Controller:
    d = MracGains()
    g = section.section("mrac")
    gains = MracGains(
        k_q=g.float("k_q", d.k_q, min=0.0, min_exclusive=True),
        k_w=g.float("k_w", d.k_w, min=0.0, min_exclusive=True),
        k_e=g.float("k_e", d.k_e, min=0.0),
        gamma_theta=g.float("gamma_theta", d.gamma_theta, min=0.0),
        gamma_lambda=g.float("gamma_lambda", d.gamma_lambda, min=0.0),
        lambda_rate=g.float("lambda_rate", d.lambda_rate, min=0.0),
        gamma_tau=g.float("gamma_tau", d.gamma_tau, min=0.0),
        filter_omega0=g.float("filter_omega0", d.filter_omega0, min=0.0, min_exclusive=True),
        filter_damping=g.float("filter_damping", d.filter_damping, min=0.0, min_exclusive=True),
        e_modification=g.float("e_modification", d.e_modification, min=0.0),
        projection=g.bool("projection", d.projection),
        tau_d_max=g.float("tau_d_max", d.tau_d_max, min=0.0, min_exclusive=True),
        adapt_from_s=g.float("adapt_from_s", d.adapt_from_s, min=0.0))
    g.done()
    lqr = section.section("position_lqr")
    k = lqr_position_gains(lqr.float("q_position", 10.0, min=0.0, min_exclusive=True),
                           lqr.float("q_velocity", 1.0, min=0.0),
                           lqr.float("r", 1.0, min=0.0, min_exclusive=True))
    lqr.done()
    a = _adaptation(belief, section)
    bounds = _bounds(belief, section)
    controller = MracController(belief, gains, k, (a.gamma_m, a.c1, a.k_cl_m), _history(section),
                                bounds.mass_kg, (bounds.inertia_min_kg_m2, bounds.inertia_max_kg_m2),
                                _limits(section)["max_tilt_rad"], a.rate_m, a.force_observer)
    section.done()
    return controller


def _backstepping(belief: Airframe, section: Section, gyro_noisy: bool) -> Controller:
    d = BacksteppingGains()
    g = section.section("backstepping")
    positive = {"min": 0.0, "min_exclusive": True}
    gains = BacksteppingGains(
        k1=g.float("k1", d.k1, **positive), c2=g.float("c2", d.c2, **positive),
        c3=g.float("c3", d.c3, **positive), c4=g.float("c4", d.c4, **positive),
        gamma=g.float("gamma", d.gamma, min=0.0), p_max=g.float("p_max", d.p_max, **positive),
        k3=g.float("k3", d.k3, **positive), l1=g.float("l1", d.l1, **positive),
        l2=g.float("l2", d.l2, **positive),
        yaw=g.str("yaw", d.yaw, choices=("zero_sideslip", "rate_damping")),
        gravity_m_s2=g.float("gravity_m_s2", d.gravity_m_s2, **positive))
    g.done()
    section.done()
    return BacksteppingController(belief, gains)


CONTROLLER_TYPES: dict[str, Callable[[Airframe, Section, bool], Controller]] = {
    "geometric": _geometric,
    "adaptive": _icl_builder("adaptive"),
    "icl": _icl_builder("icl"),
    "mrac": _mrac,
    "backstepping": _backstepping,
}


def build_controller(kind: str, belief: Airframe, section: Section,
                     gyro_noisy: bool = False) -> Controller:
    return CONTROLLER_TYPES[kind](belief, section, gyro_noisy)
