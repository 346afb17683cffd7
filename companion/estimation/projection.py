"""Keep parameter estimates physical: bounds on mass and inertia, the inertia triangle.

Discrete projection after each adaptation step (the Euclidean projection onto the convex set
of admissible parameters): mass into ``[m_min, m_max]``; each principal moment into
``[J_min, J_max]``; and the triangle inequalities ``J_i <= J_j + J_k`` that every rigid body's
principal moments satisfy. A violated triangle inequality is corrected by the projection
onto its plane ``J_i − J_j − J_k = 0`` (normal (1, −1, −1)/√3), repeated with the bounds
until all hold (the set is an intersection of half-spaces, so alternating projections
converge; three rounds are plenty because at most one triangle inequality can be violated).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def project_inertia(j, j_min, j_max):
    out = j.copy()
    for _ in range(3):
        for i in range(3):
            out[i] = min(max(out[i], j_min[i]), j_max[i])
        ok = True
        for i in range(3):
            a, b = out[(i + 1) % 3], out[(i + 2) % 3]
            excess = out[i] - a - b
            if excess > 0.0:
                ok = False
                step = excess / 3.0
                out[i] -= step
                out[(i + 1) % 3] += step
                out[(i + 2) % 3] += step
        if ok:
            break
    return out
