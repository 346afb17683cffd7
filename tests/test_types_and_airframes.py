"""Typed values reject non-finite input once; airframes validate their physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.airframes import load_airframe, shipped_names, with_fields
from companion.config import ConfigError
from companion.types import (GRAVITY_M_S2, Command, NonFiniteError, Reference, VectorPart,
                             VehicleState)
from sitl_plant.physics.plant import Plant

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def test_vehicle_state_rejects_nan_and_names_the_field():
    with pytest.raises(NonFiniteError, match="omega_frd_rad_s"):
        VehicleState(0.0, np.zeros(3), np.zeros(3), LEVEL, np.array([0.0, math.nan, 0.0]))
    with pytest.raises(NonFiniteError, match="t_s"):
        VehicleState(math.inf, np.zeros(3), np.zeros(3), LEVEL, np.zeros(3))
    with pytest.raises(ValueError, match="unit quaternion"):
        VehicleState(0.0, np.zeros(3), np.zeros(3), np.array([2.0, 0, 0, 0]), np.zeros(3))
    with pytest.raises(ValueError, match="shapes"):
        VehicleState(0.0, np.zeros(2), np.zeros(3), LEVEL, np.zeros(3))


def test_values_are_frozen_copies():
    p = np.array([1.0, 2.0, 3.0])
    state = VehicleState(0.0, p, [0, 0, 0], [1, 0, 0, 0], [0, 0, 0])
    p[0] = 99.0
    assert state.p_ned_m[0] == 1.0
    with pytest.raises(ValueError):
        state.p_ned_m[0] = 5.0
    ref = Reference.hover([0, 0, -1])
    with pytest.raises(ValueError):
        ref.flat_ned[0, 0] = 1.0
    with pytest.raises(NonFiniteError, match="flat_ned"):
        Reference.from_derivatives([0, 0, -1], v_ned_m_s=[math.nan, 0, 0])
    with pytest.raises(NonFiniteError, match="thrust_n"):
        Command(math.nan, np.zeros(3))
    with pytest.raises(NonFiniteError, match="rate_ff_frd_rad_s"):
        Command(1.0, np.zeros(3), rate_ff_frd_rad_s=[0.0, math.inf, 0.0])
    with pytest.raises(NonFiniteError, match="moment_frd_nm"):
        Command(1.0, [math.nan, 0.0, 0.0], rate_ff_frd_rad_s=np.zeros(3))
    ff = np.zeros(3)
    cmd = Command(1.0, np.zeros(3), rate_ff_frd_rad_s=ff)
    ff[0] = 5.0
    assert cmd.rate_ff_frd_rad_s[0] == 0.0 and not cmd.rate_ff_frd_rad_s.flags.writeable


@pytest.mark.parametrize("name", shipped_names())
def test_shipped_airframes_have_thrust_to_weight_near_two(name):
    af = load_airframe(name)
    assert 1.9 < af.thrust_to_weight < 2.1
    assert 0.0 < af.hover_command < 1.0
    np.testing.assert_allclose(af.motor.thrust_for_command(af.hover_command) * af.rotor_count,
                               af.mass_kg * GRAVITY_M_S2, rtol=1e-12)


@pytest.mark.parametrize("override, message", [
    ({"inertia": [0.01, 0.01, 0.05]}, r"violate J1 \+ J2 >= J3"),
    ({"inertia": [[0.01, 0.002, 0], [0, 0.01, 0], [0, 0, 0.02]]}, "expected a symmetric matrix"),
    ({"geometry": "octo"}, "airframe.geometry: expected one of quad_x, quad_plus, hexa_x"),
    ({"motor": {"speed_min": 2000}}, "airframe.motor.speed_min: must be below speed_max"),
    ({"motor": {"model": "dc", "dc": {"supply_voltage": 5.0}}}, "cannot reach speed_max"),
    ({"motor": {"k_f": 0}}, "airframe.motor.k_f: expected a number > 0"),
    ({"rotors": 4}, "airframe.rotors: unknown key"),
    ({"scale": {"mass": "heavy"}}, "airframe.scale.mass: expected a factor >= 0"),
    ({"scale": {"inertia": [1.0, 2.0]}}, "airframe.scale.inertia: expected 3 factors, got 2"),
    ({"scale": {"motor": {"spin": 2}}}, "airframe.scale.motor.spin: the airframe has no numeric"),
    ({"motor": {"thrust_linear": 0.95}}, "airframe.motor.thrust_linear: expected a number <= 0.9"),
    ({"rotor_effectiveness": [1, 1, 1]}, "airframe.rotor_effectiveness: expected a list of 4"),
    ({"rotor_effectiveness": [1, 1.2, 1, 1]}, "airframe.rotor_effectiveness: each rotor's is at"),
    ({"rotor_effectiveness": [1, -0.1, 1, 1]}, r"airframe.rotor_effectiveness\[1\]: expected a"),
])
def test_bad_airframes_get_one_line_errors(override, message):
    with pytest.raises(ConfigError, match=message) as info:
        load_airframe({"base": "seed000-quad", **override}, "s.yaml")
    assert "\n" not in str(info.value)


def test_scale_multiplies_fields_of_the_airframe_and_a_belief_scales_the_truth():
    base = load_airframe("seed000-quad")
    af = load_airframe({"base": "seed000-quad", "scale": {
        "mass": 1.2, "inertia": [1.5, 1.0, 0.5], "motor": {"time_constant": 2.0}}})
    assert af.mass_kg == pytest.approx(1.2 * base.mass_kg, rel=1e-12)
    np.testing.assert_allclose(af.inertia_diagonal, base.inertia_diagonal * [1.5, 1.0, 0.5])
    assert af.motor.time_constant_s == pytest.approx(2.0 * base.motor.time_constant_s)
    assert af.motor.k_f_n_s2 == base.motor.k_f_n_s2
    belief = with_fields({"base": "seed000-quad", "scale": {"mass": 1.2}},
                         {"scale": {"mass": 0.5}}, "s.yaml", "controller.belief")
    assert belief.mass_kg == pytest.approx(0.6 * base.mass_kg, rel=1e-12)


def test_full_inertia_tensor_is_accepted():
    af = load_airframe({"base": "seed000-quad",
                        "inertia": [[0.013, 0.001, 0.0], [0.001, 0.014, 0.0], [0.0, 0.0, 0.024]]})
    assert af.inertia_kg_m2[0, 1] == 0.001


def test_accelerometer_reads_specific_force():
    af = load_airframe("seed000-quad")
    plant = Plant(af)
    plant.reset([0, 0, -5], np.zeros(3), LEVEL, np.zeros(3))
    hover = np.full(4, af.hover_command)
    np.testing.assert_allclose(plant.specific_force_frd_m_s2(hover), [0, 0, -GRAVITY_M_S2],
                               atol=1e-12)
    plant.x[13:17] = 0.0  # rotors stopped mid-air: a free-falling accelerometer reads zero
    dyn_free = plant.specific_force_frd_m_s2(np.zeros(4))
    np.testing.assert_allclose(dyn_free, [0, 0, 0], atol=1e-12)
    plant.reset([0, 0, 0], np.zeros(3), LEVEL, np.zeros(3), on_ground=True)
    np.testing.assert_allclose(plant.specific_force_frd_m_s2(np.zeros(4)), [0, 0, -GRAVITY_M_S2])


def test_the_checked_constructors_build_what_the_validating_ones_do():
    """VehicleState/Reference/Command.checked (for producers that validated: the harness's
    sensors, a reference table, a compiled controller) hold the same fields as the
    constructors that check."""
    from companion.types import Command, Reference, VehicleState

    p, v, w = (np.array(x, dtype=float) for x in ([1, 2, -3], [0.1, 0, 0], [0, 0.2, 0]))
    q, u = np.array([1.0, 0, 0, 0]), np.array([0.4, 0.5, 0.5, 0.6])
    for arr in (p, v, w, q, u):
        arr.setflags(write=False)
    made = [(VehicleState(1.0, p, v, q, w, False, None, u), VehicleState.checked(
                1.0, p, v, q, w, False, None, u)),
            (Reference(np.ones((5, 3)), 0.1, 0.2, 0.3), Reference.checked(
                np.ones((5, 3)), 0.1, 0.2, 0.3)),
            (Command(2.0, w, q, v), Command.checked(2.0, w, q, v))]
    for validated, trusted in made:
        for name in type(validated).__slots__:
            a, b = getattr(validated, name), getattr(trusted, name)
            assert (a is None and b is None) or np.array_equal(a, b), name


def test_rotor_effectiveness_is_the_simulated_vehicles_not_a_beliefs():
    """A weak or failed rotor (``rotor_effectiveness``) is the plant's: the controllers allocate
    for healthy rotors, so a belief does not inherit it and may not set it."""
    from companion.daemon.flight_config import flight_config_from_mapping
    from sitl_plant.physics.plant import Plant

    spec = {"base": "seed000-quad", "rotor_effectiveness": [1.0, 0.8, 1.0, 0.0]}
    truth = load_airframe(spec)
    np.testing.assert_array_equal(Plant(truth).efficiency, [1.0, 0.8, 1.0, 0.0])
    np.testing.assert_array_equal(load_airframe("seed000-quad").rotor_effectiveness, np.ones(4))
    np.testing.assert_array_equal(with_fields(spec, {}, "s", "belief").rotor_effectiveness,
                                  np.ones(4))
    with pytest.raises(ConfigError, match="belief.rotor_effectiveness: the controllers") as info:
        with_fields("seed000-quad", {"rotor_effectiveness": 0.9}, "s", "belief")
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="airframe: rotor_effectiveness: the controllers"):
        flight_config_from_mapping({"airframe": spec}, "flight.yaml")


def test_a_vector_part_reads_its_slot_and_refuses_a_write():
    """Reference's rows, the plant's state parts and the controllers' estimates are
    VectorParts: a view of the vector (or its converted value), never a silent shadow."""
    ref = Reference.from_derivatives([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    assert ref.p_ned_m.tolist() == [1.0, 2.0, 3.0] and ref.v_ned_m_s.tolist() == [4.0, 5.0, 6.0]
    assert np.shares_memory(ref.a_ned_m_s2, ref.flat_ned)

    class Holder:
        part = VectorPart("x", slice(1, 3))
        scalar = VectorPart("x", 0, float, doc="the first element")

        def __init__(self):
            self.x = np.arange(4.0)

    holder = Holder()
    assert holder.part.tolist() == [1.0, 2.0] and type(holder.scalar) is float
    assert Holder.scalar.__doc__ == "the first element"
    with pytest.raises(AttributeError, match="read-only"):
        holder.part = np.zeros(2)
    plant = Plant(load_airframe("seed000-quad"))
    with pytest.raises(AttributeError, match="read-only"):
        plant.p_ned_m = np.zeros(3)
