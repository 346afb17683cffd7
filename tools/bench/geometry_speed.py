"""Per-call cost of companion.geometry from Python, against scipy's Rotation for the same work.

    python tools/bench/geometry_speed.py
"""

from __future__ import annotations

import timeit

import numpy as np
from scipy.spatial.transform import Rotation

from companion import geometry as g

N = 20000


def per_call_us(fn) -> float:
    fn()  # compile / warm up
    return min(timeit.repeat(fn, number=N, repeat=5)) / N * 1e6


def main() -> None:
    rng = np.random.default_rng(0)
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    p = rng.standard_normal(4)
    p /= np.linalg.norm(p)
    r = g.quat_to_rotmat(q)
    rd = g.quat_to_rotmat(p)
    sq, sp = Rotation.from_quat(g.quat_to_xyzw(q)), Rotation.from_quat(g.quat_to_xyzw(p))
    rows = [
        ("quat -> rotation matrix", lambda: g.quat_to_rotmat(q),
         lambda: Rotation.from_quat(g.quat_to_xyzw(q)).as_matrix()),
        ("rotation matrix -> quat", lambda: g.rotmat_to_quat(r),
         lambda: Rotation.from_matrix(r).as_quat()),
        ("quat product", lambda: g.quat_multiply(p, q), lambda: (sp * sq).as_quat()),
        ("quat log (rotation vector)", lambda: g.quat_to_rotvec(q), lambda: sq.as_rotvec()),
        ("SO(3) attitude error e_R", lambda: g.so3_attitude_error(r, rd),
         lambda: (Rotation.from_matrix(rd).inv() * Rotation.from_matrix(r)).as_rotvec()),
        ("hat", lambda: g.hat(q[:3]), None),
    ]
    print(f"{'operation':30s} {'ours (us)':>10s} {'scipy (us)':>11s} {'ratio':>7s}")
    for name, ours, theirs in rows:
        a = per_call_us(ours)
        if theirs is None:
            print(f"{name:30s} {a:10.2f} {'-':>11s} {'-':>7s}")
        else:
            b = per_call_us(theirs)
            print(f"{name:30s} {a:10.2f} {b:11.2f} {b / a:6.1f}x")


if __name__ == "__main__":
    main()
