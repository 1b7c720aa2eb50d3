"""Pure numerics for TORO's whole-body control: balancing controller, wrench QP, fingers, walking plans.

This package never imports ``toro_envs`` or ``expert``: it takes a pinocchio model, frame names
and numbers as arguments (DESIGN.md, direction of imports).
"""

from controllers.balancing import BalancingController, ContactPlan, ControllerInfo, FootTarget, RobotState, Targets
from controllers.config import BalancingConfig, ContactModel, ControllerConfigError
from controllers.dcm import WalkPlan, WalkSample, WalkTiming, dcm_recursion, dcm_tracking_force
from controllers.fingers import FingerController
from controllers.footprints import ConvexSet, convex_polygon, polygon_distance, rectangle_corners
from controllers.footsteps import BodyClearance, Footstep, FootstepPlan, FootstepPlanner, StepLimits
from controllers.support import com_is_valid, support_margin, support_polygon
from controllers.swing import SIDES, SwingTrajectory, load_share, swing_footprint
from controllers.wrench_qp import WrenchQP, WrenchSolution, WrenchSolver, build_wrench_qp

__all__ = [
    "BalancingConfig",
    "BalancingController",
    "ContactModel",
    "ControllerConfigError",
    "ControllerInfo",
    "FingerController",
    "ContactPlan",
    "FootTarget",
    "RobotState",
    "Targets",
    "WrenchQP",
    "WrenchSolution",
    "WrenchSolver",
    "build_wrench_qp",
    "com_is_valid",
    "support_margin",
    "support_polygon",
    "ConvexSet",
    "convex_polygon",
    "polygon_distance",
    "rectangle_corners",
    "BodyClearance",
    "Footstep",
    "FootstepPlan",
    "FootstepPlanner",
    "StepLimits",
    "SIDES",
    "SwingTrajectory",
    "load_share",
    "swing_footprint",
    "WalkPlan",
    "WalkSample",
    "WalkTiming",
    "dcm_recursion",
    "dcm_tracking_force",
]
