"""What a flight flew against its plan (no I/O): each waypoint's closest approach, the
tracking error along the reference, the flown path's distance from the planned one whatever
its timing. ``mission fly`` reports these (:mod:`mission.fly`)."""

from __future__ import annotations

import numpy as np

PATH_SAMPLE_HZ = 100.0  # the planned path's samples: 2 cm apart at 2 m/s


def passes(p: np.ndarray, waypoints: np.ndarray) -> list[int]:
    """The sample at which the flight passed each waypoint, in order: the indices
    i_0 <= i_1 <= ... that minimise the summed distances (dynamic programming; a loop that ends
    where it began is matched at its start and at its end)."""
    cost = np.linalg.norm(p - waypoints[0], axis=1)
    back = []
    for w in waypoints[1:]:
        best = np.minimum.accumulate(cost)  # the cheapest earlier pass, up to each sample
        arg = np.zeros(len(cost), dtype=int)
        for i in range(1, len(cost)):  # where that cheapest pass was
            arg[i] = arg[i - 1] if cost[arg[i - 1]] <= cost[i] else i
        back.append(arg)
        cost = best + np.linalg.norm(p - w, axis=1)
    at = [int(np.argmin(cost))]
    for arg in reversed(back):
        at.append(int(arg[at[-1]]))
    return at[::-1]


def path_errors(p: np.ndarray, waypoints: np.ndarray, result) -> dict:
    """How far the flown positions ``p`` (NED, at least one) were from the planned path of
    ``result`` (a :class:`~mission.planner.Plan`), whatever their timing: each position's
    distance to the path (sampled at PATH_SAMPLE_HZ of its time), from the first waypoint's
    closest approach to the last's; and each waypoint's closest approach."""
    times = np.linspace(0.0, result.duration_s, max(2, int(result.duration_s * PATH_SAMPLE_HZ)))
    planned = result.trajectory.sample(times)[0][:, 0]
    at = passes(p, waypoints)
    closest = [float(np.linalg.norm(p[i] - w)) for i, w in zip(at, waypoints)]
    leg = p[at[0]:at[-1] + 1]
    d = np.array([np.min(np.linalg.norm(planned - x, axis=1)) for x in leg])
    return {"path": {"rmse_m": float(np.sqrt(np.mean(d ** 2))), "max_m": float(d.max())},
            "waypoint_errors_m": closest, "max_waypoint_error_m": max(closest)}


def track_errors(track: dict[str, np.ndarray], waypoints: np.ndarray) -> dict:
    """The tracking error of a flown ``track`` (``controller.csv``'s columns: ``t_s``,
    ``p_*_m``, ``error_m``) and each waypoint's closest approach; None where nothing flew."""
    if len(track["t_s"]) == 0:
        return {"tracking": {"rmse_m": None, "max_error_m": None},
                "waypoint_errors_m": [None] * len(waypoints)}
    p = np.column_stack([track["p_n_m"], track["p_e_m"], track["p_d_m"]])
    err = track["error_m"]
    closest = [float(np.min(np.linalg.norm(p - w, axis=1))) for w in waypoints]
    return {"tracking": {"rmse_m": float(np.sqrt(np.mean(err ** 2))),
                         "max_error_m": float(err.max()),
                         "flown_s": float(track["t_s"][-1] - track["t_s"][0])},
            "waypoint_errors_m": closest, "max_waypoint_error_m": max(closest)}
