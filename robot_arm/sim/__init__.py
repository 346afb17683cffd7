"""Simulated manipulators for seeds 002 and 004, apart from the multirotor: the arms
(:mod:`~robot_arm.sim.two_link`, :mod:`~robot_arm.sim.rrp`) and the harness that flies the
laws of :mod:`robot_arm.control` on them (:mod:`~robot_arm.sim.harness`: RK4, zero-order-hold
control at a sample period or continuous-time laws, encoder quantization, Coulomb friction)."""
