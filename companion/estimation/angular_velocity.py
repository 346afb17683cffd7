"""Angular-velocity observer of seed 000 ("Estimator of the Angular Velocity").

Prediction with the current inertia estimate and the applied moment, then a correction
toward the gyro:

    Ω̂ₖ⁻ = Ω̂ₖ₋₁ + Δt Ĵ⁻¹ (M − Ω̂ₖ₋₁ × Ĵ Ω̂ₖ₋₁)
    Ω̂ₖ  = Ω̂ₖ⁻ + K_Ω (Ω_meas − Ω̂ₖ⁻)

The seed leaves open whether the products use the measured or the estimated rate; the
estimate is used here (it is the less noisy of the two). Row 2 of the seed's expansion has
a sign typo, (J_xx − J_zz) for (J_zz − J_xx); the vector form above has none. For white gyro
noise the steady-state variance of Ω̂ is K_Ω/(2 − K_Ω) of the gyro's (0.11 at K_Ω = 0.2), at
the price of a lag of about Δt (1 − K_Ω)/K_Ω behind model errors.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from companion.geometry import cross, matvec


@njit(cache=True)
def observe_rates(omega_hat, moment_frd_nm, inertia_kg_m2, dt, omega_meas, gain):
    """One observer step; ``inertia_kg_m2`` is the (symmetric) inertia matrix estimate."""
    j_omega = matvec(inertia_kg_m2, omega_hat)
    predicted = omega_hat + dt * np.linalg.solve(inertia_kg_m2,
                                                 moment_frd_nm - cross(omega_hat, j_omega))
    return predicted + gain * (omega_meas - predicted)
