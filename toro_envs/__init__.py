"""toro-envs: Gymnasium environments for bipedal humanoid grasping with a simulated DLR TORO.

Importing the package registers the environment ids (see :mod:`toro_envs.registration`).
"""

__version__ = "0.1.0"
