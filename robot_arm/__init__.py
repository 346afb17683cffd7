"""The robot-arm seeds (002, 004) reproduced on simulated arms of their own, apart from the
multirotor product: the laws (:mod:`robot_arm.control`, pure like ``companion.control``)
and the arms with their harness and experiments (:mod:`robot_arm.sim`). Nothing of
``companion``, ``sitl_plant`` or ``mission`` imports it (tests/test_architecture.py); it
stands on ``companion.estimation.velocity_observer``, seed 002's observer, which the
multirotor flies too."""
