"""Shipped airframes and the loader for airframe files and overrides.

An airframe is given as a shipped name (``seed000-quad``), a path to a YAML file of the same
form as the shipped ones, or a mapping ``{base: NAME, mass: .., inertia: [..], ...}`` whose
fields replace the base's (``motor`` is merged key by key). Such a mapping (and a
controller's belief) may also hold ``scale``: factors for numeric fields of the result,
``{scale: {mass: 1.2, inertia: 1.5, motor: {time_constant: 2.0}}}`` (a vector field takes one
factor or one per element), so that one campaign or belief can say "20 % heavier, motors
twice as slow" of any airframe. Keys and units:

=============== ===================================================== ==============
key             meaning                                               unit
=============== ===================================================== ==============
mass            total mass                                            kg
inertia         about the centre of mass: [Jxx, Jyy, Jzz] or 3 rows   kg m^2
com_offset      centre of mass from the rotor-plane centre, FRD       m
geometry        quad_x | quad_plus | hexa_x (PX4 motor numbering)
arm_length      rotor axis to centre                                  m
drag            linear drag per body axis (F = -d v_air)              N/(m/s)
rotor_effectiveness  each rotor's thrust and torque over its curve's, in  0-1
                rotor order (default 1; 0 a failed rotor): the simulated
                vehicle's (a companion's belief takes none, see with_fields)
motor.model     first_order | dc
motor.k_f       rotor thrust k_f w^2                                  N/(rad/s)^2
motor.k_m       rotor drag torque k_m w^2                             N m/(rad/s)^2
motor.speed_min idle speed                                            rad/s
motor.speed_max full-command speed                                    rad/s
motor.time_constant  first-order spin-up lag                          s
motor.time_constant_down_ratio  the lag slowing down, of time_constant (default 1)  -
motor.thrust_linear  the share of the thrust linear in the speed (0-0.9; same full thrust)  -
motor.dc.*      resistance (ohm), inductance (H), torque_constant (N m/A),
                back_emf_constant (V s/rad), viscous_friction (N m s/rad),
                rotor_inertia (kg m^2), supply_voltage (V)
aerodynamics.*  optional, all 0 by default (:class:`companion.types.Aerodynamics`):
                rotor_drag k_d (N/(rad/s m/s)), inflow k_z (N/(rad/s m/s)),
                translational_lift k_h (N/(m/s)^2), flapping k_flap
                (N m/(rad/s m/s)), parasitic_drag c_D [3] (N/(m/s)^2),
                ground_effect_rotor_radius (m)
=============== ===================================================== ==============
"""

from __future__ import annotations

import copy
import functools
import logging
import math
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from companion.config import ConfigError, Section, describe as _describe, load_yaml
from companion.types import Aerodynamics, Airframe, DcMotor, MotorModel

log = logging.getLogger(__name__)

GEOMETRIES = ("quad_x", "quad_plus", "hexa_x")
TRIANGLE_TOLERANCE = 0.02  # J1 + J2 may fall this far short of J3 (rounded published figures)

# (azimuth from body +x toward +y in degrees, spin: +1 counter-clockwise seen from above),
# in PX4's motor order (PX4 airframe reference and CA_ROTORn_* defaults).
_LAYOUTS: dict[str, tuple[tuple[float, int], ...]] = {
    "quad_x": ((45.0, 1), (225.0, 1), (315.0, -1), (135.0, -1)),
    "quad_plus": ((90.0, 1), (270.0, 1), (0.0, -1), (180.0, -1)),
    "hexa_x": ((90.0, -1), (270.0, 1), (330.0, -1), (150.0, 1), (30.0, 1), (210.0, -1)),
}


def shipped_names() -> list[str]:
    folder = resources.files(__name__)
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def _shipped_document(name: str, source: str, key: str) -> tuple[dict, str]:
    path = resources.files(__name__) / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"{source}: {key}: unknown airframe {name!r} "
                          f"(shipped: {', '.join(shipped_names())}; or give a .yaml path)")
    return copy.deepcopy(_parsed(str(path))), f"airframe {name}"


@functools.lru_cache(maxsize=None)
def _parsed(path: str) -> Any:
    """A shipped airframe file, parsed once per process: a campaign builds each of its
    scenarios twice (validated up front, flown in a worker), and parsing the YAML took 90 %
    of that (5 ms a file)."""
    return load_yaml(Path(path))


MAX_BASE_DEPTH = 8  # files naming bases naming bases: deeper is a loop


def _resolve(spec: Any, source: str, key: str, base_dir: Path | None,
             depth: int = 0) -> tuple[dict, str]:
    """The airframe document a spec names (its ``base`` chain merged), and where it came from.

    The same two forms everywhere, inline or in a file: the full set of fields, or ``base``
    (a shipped name or a .yaml path, relative to the file or document naming it) plus the
    fields that differ from it.
    """
    if depth > MAX_BASE_DEPTH:
        raise ConfigError(f"{source}: {key}: more than {MAX_BASE_DEPTH} levels of 'base' (a "
                          f"file that is its own base?)")
    if isinstance(spec, str):
        if spec.endswith((".yaml", ".yml")):
            path = Path(spec)
            if base_dir is not None and not path.is_absolute():
                path = base_dir / path
            doc = load_yaml(path)
            if not isinstance(doc, dict):
                raise ConfigError(f"{path}: expected a mapping of airframe fields")
            if "base" in doc:
                return _with_base(doc, str(path), "", path.parent, depth)
            return doc, str(path)
        return _shipped_document(spec, source, key)
    if isinstance(spec, dict):
        if "base" not in spec:
            raise ConfigError(f"{source}: {key}: an airframe mapping needs 'base' (a shipped "
                              f"name or a .yaml path)")
        return _with_base(spec, source, key, base_dir, depth)
    raise ConfigError(f"{source}: {key}: expected an airframe name, a .yaml path or a mapping, "
                      f"got {_describe(spec)}")


def _with_base(doc: dict, source: str, key: str, base_dir: Path | None,
               depth: int) -> tuple[dict, str]:
    base_key = ".".join(p for p in (key, "base") if p)
    if not isinstance(doc["base"], str):
        raise ConfigError(f"{source}: {base_key}: expected a shipped airframe name or a .yaml "
                          f"path, got {_describe(doc['base'])}")
    base, _ = _resolve(doc["base"], source, base_key, base_dir, depth + 1)
    return _merged(base, {k: v for k, v in doc.items() if k != "base"}, source, key), source


def _merged(base: dict, fields: dict, source: str, key: str) -> dict:
    """``base`` with ``fields`` merged in, then their ``scale`` applied."""
    scale = fields.get("scale")
    out = merge_fields(base, {k: v for k, v in fields.items() if k != "scale"})
    if scale is not None:
        out = scaled_fields(out, scale, source, ".".join(p for p in (key, "scale") if p))
    return out


def scaled_fields(doc: dict, scale: Any, source: str, key: str) -> dict:
    """``doc`` with each numeric field named in ``scale`` multiplied by its factor (nested
    mappings by their own ``scale`` mapping; a list field by one factor or one per element)."""
    if not isinstance(scale, dict):
        raise ConfigError(f"{source}: {key}: expected a mapping of factors, got "
                          f"{_describe(scale)}")
    out = dict(doc)
    for name, factor in scale.items():
        where = f"{key}.{name}"
        value = out.get(name)
        if isinstance(factor, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: {where}: the airframe has no mapping {name!r}")
            out[name] = scaled_fields(value, factor, source, where)
            continue
        factors = factor if isinstance(factor, list) else None
        for f in (factors if factors is not None else [factor]):
            if isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f) \
                    or f < 0.0:
                raise ConfigError(f"{source}: {where}: expected a factor >= 0, got {f!r}")
        if isinstance(value, list):
            if factors is not None and len(factors) != len(value):
                raise ConfigError(f"{source}: {where}: expected {len(value)} factors, got "
                                  f"{len(factors)}")
            if not all(isinstance(v, (int, float)) for v in value):
                raise ConfigError(f"{source}: {where}: only a vector of numbers can be scaled")
            out[name] = [float(v) * float(factors[i] if factors is not None else factor)
                         for i, v in enumerate(value)]
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            if factors is not None:
                raise ConfigError(f"{source}: {where}: {name} is a number: expected one factor")
            out[name] = float(value) * float(factor)
        else:
            raise ConfigError(f"{source}: {where}: the airframe has no numeric field {name!r}")
    return out


def merge_fields(base: dict, override: dict) -> dict:
    """``base`` with ``override``'s fields; nested mappings (``motor``, ``motor.dc``) merge."""
    out = dict(base)
    for k, v in override.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge_fields(out[k], v)
        else:
            out[k] = v
    return out


def load_airframe(spec: Any, source: str = "<airframe>", key: str = "airframe",
                  base_dir: Path | None = None) -> Airframe:
    """Load and validate an airframe from a name, a path or an override mapping."""
    doc, origin = _resolve(spec, source, key, base_dir)
    where_key = key if origin == source else ""
    return airframe_from_section(Section(doc, origin, where_key))


def inertia_matrix(section: Section, key: str, value: Any) -> np.ndarray:
    """A symmetric positive-definite inertia from [Jxx, Jyy, Jzz] or three rows."""
    if isinstance(value, list) and len(value) == 3 and all(isinstance(r, list) for r in value):
        j = np.array([section.check_vector(f"{key}[{i}]", row, 3) for i, row in enumerate(value)])
        if not np.allclose(j, j.T, rtol=0.0, atol=1e-12):
            raise section.error(key, "expected a symmetric matrix")
    else:
        j = np.diag(section.check_vector(key, value, 3, min=0.0))
    eig = np.linalg.eigvalsh(j)
    if eig[0] <= 0.0:
        raise section.error(key, f"expected a positive-definite inertia, eigenvalues {eig.tolist()}")
    # A rigid body's principal moments obey the triangle inequality J1 + J2 >= J3. Published
    # figures are rounded (a flat body sits on the boundary): a shortfall within
    # TRIANGLE_TOLERANCE is accepted, with a warning naming it.
    shortfall = 1.0 - (eig[0] + eig[1]) / eig[2]
    if shortfall > TRIANGLE_TOLERANCE:
        raise section.error(key, f"principal moments {eig.tolist()} violate J1 + J2 >= J3 by "
                                 f"{100 * shortfall:.2g} % (no rigid body has them; "
                                 f"{100 * TRIANGLE_TOLERANCE:g} % is accepted as rounding)")
    if shortfall > 1e-9:
        log.warning("%s: principal moments %s are %.2g %% short of J1 + J2 >= J3: accepted as "
                    "a rounding of published figures", section.where(key), eig.tolist(),
                    100 * shortfall)
    return j


def _motor(section: Section) -> MotorModel:
    dc = None
    if section.has("dc"):
        d = section.section("dc")
        dc = DcMotor(
            resistance_ohm=d.float("resistance", min=0.0, min_exclusive=True),
            inductance_h=d.float("inductance", min=0.0, min_exclusive=True),
            torque_constant_nm_a=d.float("torque_constant", min=0.0, min_exclusive=True),
            back_emf_v_s_rad=d.float("back_emf_constant", min=0.0, min_exclusive=True),
            viscous_friction_nm_s_rad=d.float("viscous_friction", 0.0, min=0.0),
            rotor_inertia_kg_m2=d.float("rotor_inertia", min=0.0, min_exclusive=True),
            supply_voltage_v=d.float("supply_voltage", min=0.0, min_exclusive=True),
        )
        d.done()
    model = section.str("model", "first_order", choices=("first_order", "dc"))
    motor = MotorModel(
        k_f_n_s2=section.float("k_f", min=0.0, min_exclusive=True),
        k_m_nm_s2=section.float("k_m", min=0.0),
        speed_min_rad_s=section.float("speed_min", 0.0, min=0.0),
        speed_max_rad_s=section.float("speed_max", min=0.0, min_exclusive=True),
        time_constant_s=section.float("time_constant", min=0.0, min_exclusive=True),
        model=model,
        dc=dc,
        thrust_linear=section.float("thrust_linear", 0.0, min=0.0, max=0.9),
        time_constant_down_ratio=section.float("time_constant_down_ratio", 1.0, min=0.1,
                                               max=10.0),
    )
    section.done()
    if motor.speed_min_rad_s >= motor.speed_max_rad_s:
        raise section.error("speed_min", "must be below speed_max")
    if model == "dc":
        if motor.thrust_linear != 0.0:
            raise section.error("thrust_linear", "is for the first_order model (the DC drive's "
                                                 "load is k_m w^2)")
        if dc is None:
            raise section.error("model", "'dc' needs a motor.dc mapping of drive constants")
        needed = float(motor.dc_voltage_for_speed(motor.speed_max_rad_s))
        if needed > dc.supply_voltage_v:
            raise section.error("dc.supply_voltage", f"{dc.supply_voltage_v:g} V cannot reach "
                                f"speed_max ({needed:.2f} V needed at steady state)")
    return motor


def _aerodynamics(section: Section) -> Aerodynamics:
    coefficient = section.nonnegative
    aero = Aerodynamics(
        rotor_drag=coefficient("rotor_drag"), inflow=coefficient("inflow"),
        translational_lift=coefficient("translational_lift"), flapping=coefficient("flapping"),
        parasitic_drag=tuple(float(v) for v in section.vector("parasitic_drag", 3, [0.0] * 3,
                                                              scalar_ok=True, min=0.0)),
        ground_effect_rotor_radius_m=coefficient("ground_effect_rotor_radius"))
    section.done()
    return aero


def airframe_from_section(section: Section) -> Airframe:
    name = section.str("name", "custom")
    mass = section.float("mass", min=0.0, min_exclusive=True)
    inertia = inertia_matrix(section, "inertia", section.raw("inertia"))
    com = section.vector("com_offset", 3, [0.0, 0.0, 0.0])
    geometry = section.str("geometry", choices=GEOMETRIES)
    arm = section.float("arm_length", min=0.0, min_exclusive=True)
    drag = section.vector("drag", 3, [0.0, 0.0, 0.0], scalar_ok=True, min=0.0)
    motor = _motor(section.section("motor"))
    aero = _aerodynamics(section.section("aerodynamics", None))
    layout = _LAYOUTS[geometry]
    effectiveness = section.vector("rotor_effectiveness", len(layout), [1.0] * len(layout),
                                   scalar_ok=True, min=0.0)
    if np.any(effectiveness > 1.0):
        raise section.error("rotor_effectiveness", "each rotor's is at most 1 (its curve's "
                                                   "thrust); a stronger rotor is a new curve")
    section.done()
    positions = np.array([[arm * math.cos(math.radians(a)), arm * math.sin(math.radians(a)), 0.0]
                          for a, _ in layout])
    spin = np.array([float(s) for _, s in layout])
    return Airframe(name=name, mass_kg=mass, inertia_kg_m2=inertia, com_offset_frd_m=com,
                    geometry=geometry, arm_length_m=arm, rotor_positions_frd_m=positions,
                    rotor_spin=spin, motor=motor, drag_frd_n_s_m=drag, aerodynamics=aero,
                    rotor_effectiveness=effectiveness)


def with_fields(airframe_spec: Any, fields: dict, source: str, key: str,
                base_dir: Path | None = None) -> Airframe:
    """The airframe ``airframe_spec`` with some fields replaced (a controller's belief).

    A belief has every rotor at full effectiveness: the controllers' allocation takes no
    other, so a simulated vehicle's weak rotor (the truth's ``rotor_effectiveness``) is not
    inherited, and a belief or a companion's airframe that sets one is refused."""
    if not isinstance(fields, dict):
        raise ConfigError(f"{source}: {key}: expected a mapping of airframe fields, got "
                          f"{_describe(fields)}")
    if "rotor_effectiveness" in fields:
        raise ConfigError(f"{source}: {key}.rotor_effectiveness: the controllers allocate for "
                          f"rotors at full effectiveness; the key is the simulated vehicle's")
    doc, _ = _resolve(airframe_spec, source, "airframe", base_dir)
    doc = {k: v for k, v in doc.items() if k != "rotor_effectiveness"}
    return airframe_from_section(Section(_merged(doc, fields, source, key), source, key))
