"""Keep parameter estimates physical: bounds on mass and inertia, the inertia triangle.

Discrete projection after each adaptation step (the Euclidean projection onto the convex set
of admissible parameters): mass into ``[m_min, m_max]``; each principal moment into
``[J_min, J_max]``; and the triangle inequalities ``J_i <= J_j + J_k`` that every rigid body's
principal moments satisfy, in the estimator's units. A violated inequality ``n · J <= 0`` is
corrected by the projection onto its plane (``J −= (n · J) n / |n|²``), repeated with the
bounds until all hold (the set is an intersection of half-spaces, so alternating
projections converge; three rounds are plenty because at most one triangle inequality can
be violated).

The units. The roll and pitch moments the estimator regresses on are differential thrust,
in the units of the belief's thrust coefficient ``k_f``; the yaw moment is the rotors' drag
torque, in those of its torque coefficient ``k_m``. An error ``r`` in the belief's ratio
``k_m / k_f`` (the rotor constant rarely measured) scales the learnt ``J_zz`` by ``r``
against ``J_xx, J_yy``, and the true triangle then holds only as

    J_zz <= s (J_xx + J_yy),   J_xx <= J_yy + s J_zz,   J_yy <= J_xx + s J_zz,   s = 1 + tol

for ``r`` within ``[1/s, s]`` (``yaw_unit_tolerance``; ``0`` is the exact triangle). Held to
the exact triangle, a belief whose ``k_f`` was 15 % high against a correct ``k_m`` pushed
seed 000's quad's ``J_xx`` 15 % above what its moments say (and ``J_zz`` 5 % below): the
quad's ``J_zz`` is 0.86 of ``J_xx + J_yy``, the Crazyflie's is already at the edge.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def project_inertia(j, j_min, j_max, yaw_unit_tolerance):
    out = j.copy()
    s = 1.0 + yaw_unit_tolerance
    # The three half-spaces n · J <= 0 (module notes), rows of normals.
    normals = ((-s, -s, 1.0), (1.0, -1.0, -s), (-1.0, 1.0, -s))
    for _ in range(3):
        for i in range(3):
            out[i] = min(max(out[i], j_min[i]), j_max[i])
        ok = True
        for n in normals:
            excess = n[0] * out[0] + n[1] * out[1] + n[2] * out[2]
            if excess > 0.0:
                ok = False
                step = excess / (n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
                out[0] -= step * n[0]
                out[1] -= step * n[1]
                out[2] -= step * n[2]
        if ok:
            break
    return out
