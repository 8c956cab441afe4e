"""The simulated rig as a driver: the entry point ``rig.sim`` names ``open_sim_rig``.

The simulated world itself (pybullet world, arm, soft gripper, camera, scenes) lives in
``ogrg_robot.sim``; this module only registers it beside the real drivers.
"""

from ogrg_robot.sim.rig import open_sim_rig

__all__ = ["open_sim_rig"]
