"""toro-envs: Gymnasium environments for bipedal humanoid grasping with a simulated DLR TORO.

Importing the package registers the environment ids of :data:`toro_envs.registration.ENV_IDS` (Balance,
Reach, Grasp, GraspReposition, GraspClutter, ApproachGrasp, in their versions) and ``TORO/GraspWeights-v0``;
``gymnasium.make("toro_envs:TORO/Grasp-v0")`` works without the import.
"""

from toro_envs.registration import ENV_IDS, register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "register_envs"]
