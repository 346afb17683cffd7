"""Manipulator control laws of seeds 002 and 004, apart from the multirotor.

- :mod:`~robot_arm.control.two_link`: seed 002's two-link direct-drive arm (inertia, Coriolis,
  desired regressor and its time derivative), the controller's model of it.
- :mod:`~robot_arm.control.rrp`: seed 004's RRP arm (H, h, the Coriolis matrix, kinetic energy)
  and its armature-controlled DC drives (time constant, gains).
- :mod:`~robot_arm.control.output_feedback`: seed 002's adaptive output feedback (positions only).
- :mod:`~robot_arm.control.passivity`: seed 002's comparison law (exact parameters, finite
  differences).
- :mod:`~robot_arm.control.decentralized`: seed 004's PV servo, gravity compensation, local and
  centralized nominal control.
- :mod:`~robot_arm.control.computed_torque`: seed 004's feedback linearization and MRAC.
- :mod:`~robot_arm.control.trajectories`: seed 002's 14-cycle experiment, rest-to-rest quintics.

Seed 002's observer is :mod:`companion.estimation.velocity_observer`, which the multirotor
uses too (``velocity_source: observer``).

Seeds 002 and 004 use their own signs (002: ``theta_tilde = theta_hat - theta``; 004: errors
desired minus actual); each module keeps its seed's signs inside and says so. The simulated arms
these laws fly are in :mod:`robot_arm.sim`.
"""
