"""Pure numerics for TORO's whole-body control: balancing controller, wrench QP, fingers.

This package never imports ``toro_envs`` or ``expert``: it takes a pinocchio model, frame names
and numbers as arguments (DESIGN.md, direction of imports).
"""

from controllers.balancing import BalancingController, ControllerInfo, RobotState, Targets
from controllers.config import BalancingConfig, ContactModel, ControllerConfigError
from controllers.fingers import FingerController
from controllers.support import com_is_valid, support_margin, support_polygon
from controllers.wrench_qp import WrenchQP, WrenchSolution, WrenchSolver, build_wrench_qp

__all__ = [
    "BalancingConfig",
    "BalancingController",
    "ContactModel",
    "ControllerConfigError",
    "ControllerInfo",
    "FingerController",
    "RobotState",
    "Targets",
    "WrenchQP",
    "WrenchSolution",
    "WrenchSolver",
    "build_wrench_qp",
    "com_is_valid",
    "support_margin",
    "support_polygon",
]
