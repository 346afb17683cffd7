"""mission.rundir: a run directory's CSV logs read back the same for ``mission fly`` and
``mission report``."""

from __future__ import annotations

import numpy as np
import pytest

from companion.config import ConfigError
from mission.rundir import last_flight, read_csv


def test_the_last_uninterrupted_fly_phase_is_the_flight(tmp_path):
    path = tmp_path / "controller.csv"
    phases = ["airborne", "fly", "fly", "airborne", "fly", "fly", "fly", "land", "idle"]
    path.write_text("t_s,phase,error_m\n" + "".join(
        f"{i * 0.004},{p},{'' if i == 5 else i}\n" for i, p in enumerate(phases)))
    ctl = read_csv(path)
    assert ctl["phase"].dtype == object and ctl["t_s"].dtype == float
    assert np.isnan(ctl["error_m"][5])  # an empty cell
    flight = last_flight(ctl)
    assert list(flight["phase"]) == ["fly"] * 3
    assert np.allclose(flight["t_s"], [0.016, 0.020, 0.024])


def test_a_log_without_a_flight_gives_empty_columns(tmp_path):
    path = tmp_path / "controller.csv"
    path.write_text("t_s,phase\n0.0,idle\n0.004,airborne\n")
    assert {k: len(v) for k, v in last_flight(read_csv(path)).items()} == {"t_s": 0, "phase": 0}


def test_an_unreadable_log_is_one_line_naming_it(tmp_path):
    with pytest.raises(ConfigError, match=r"controller\.csv: cannot read"):
        read_csv(tmp_path / "controller.csv")
