"""Simulated manipulators for seeds 002 and 004, apart from the multirotor: the arms
(:mod:`~sitl_plant.arm.two_link`, :mod:`~sitl_plant.arm.rrp`) and the harness that flies the
laws of :mod:`companion.arm` on them (:mod:`~sitl_plant.arm.harness`: RK4, zero-order-hold
control at a sample period or continuous-time laws, encoder quantization, Coulomb friction)."""
