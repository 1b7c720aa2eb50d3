"""The TORO environments (see each class's docstring for its documentation page)."""

from toro_envs.envs.balance import BalanceEnv
from toro_envs.envs.base import ToroEnv
from toro_envs.envs.tabletop import GraspEnv, GraspRepositionEnv, ReachEnv

__all__ = ["BalanceEnv", "GraspEnv", "GraspRepositionEnv", "ReachEnv", "ToroEnv"]
