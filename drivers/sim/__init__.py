"""The simulated rig as a driver: the entry point ``rig.sim`` names ``SimRig``.

The simulated world itself (pybullet world, arm, soft gripper, camera, scenes) lives in
``ogrg_robot.sim``; this module only registers it beside the real drivers.
"""

from ogrg_robot.sim.rig import SimRig

__all__ = ["SimRig"]
