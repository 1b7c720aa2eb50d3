"""The TORO environments (see each class's docstring for its documentation page)."""

from toro_envs.envs.approach import ApproachGraspEnv
from toro_envs.envs.balance import BalanceEnv
from toro_envs.envs.base import ToroEnv
from toro_envs.envs.clutter import GraspClutterEnv
from toro_envs.envs.tabletop import GraspEnv, GraspRepositionEnv, ReachEnv

__all__ = ["ApproachGraspEnv", "BalanceEnv", "GraspClutterEnv", "GraspEnv", "GraspRepositionEnv", "ReachEnv", "ToroEnv"]
