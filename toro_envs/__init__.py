"""toro-envs: Gymnasium environments for bipedal humanoid grasping with a simulated DLR TORO.

Importing the package registers the environment ids ``TORO/Balance-v0``, ``TORO/Reach-v0``,
``TORO/Grasp-v0`` and ``TORO/GraspReposition-v0`` (see :mod:`toro_envs.registration`);
``gymnasium.make("toro_envs:TORO/Grasp-v0")`` works without the import.
"""

from toro_envs.registration import ENV_IDS, register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "register_envs"]
