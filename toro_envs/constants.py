"""Names of TORO's model elements (DESIGN.md, "Names other code relies on").

Every other module takes names from here; ids are looked up once at construction, never in
``step``.
"""

from __future__ import annotations

from reachability.maps import MANIPULATION_CHAIN

SIDES = ("r", "l")
LEG_JOINTS = ("hip_roll", "hip_pitch", "thigh_rot", "knee", "ankle_roll", "ankle_pitch")
ARM_JOINTS = ("shoulder_pitch", "shoulder_abd", "upperarm_rot", "elbow", "forearm_rot", "wrist")
FINGERS = ("thumb", "index", "middle", "ring", "little")

FREE_JOINT = "root"
BASE_BODY = "pelvis"
TORSO_BODY = "torso"
HEAD_BODY = "head"
NECK_BODY = "neck"
HEAD_CAMERA = "head_rgbd"
SOLE_SITES = ("r_sole", "l_sole")
TCP_SITES = ("r_hand_tcp", "l_hand_tcp")
FOOT_BODIES = ("r_foot", "l_foot")
KEYFRAME = "stand"

#: The 25 torque-controlled body joints, in model order (legs, waist, arms).
BODY_JOINTS: tuple[str, ...] = (
    tuple(f"{s}_{j}" for s in SIDES for j in LEG_JOINTS)
    + ("waist",)
    + tuple(f"{s}_{j}" for s in SIDES for j in ARM_JOINTS)
)
#: Position-controlled neck (TORO's neck has no torque drives).
NECK_JOINTS = ("neck_yaw", "neck_pitch")
#: The six finger motors of each hand; the distal joints (``*_pip``) are coupled to them.
FINGER_ACTUATORS: dict[str, tuple[str, ...]] = {
    s: (f"{s}_thumb_rot", f"{s}_thumb_flex") + tuple(f"{s}_{f}_flex" for f in FINGERS[1:]) for s in SIDES
}
FINGER_JOINTS: dict[str, tuple[str, ...]] = {
    s: (f"{s}_thumb_rot", f"{s}_thumb_flex", f"{s}_thumb_pip")
    + tuple(f"{s}_{f}_{k}" for f in FINGERS[1:] for k in ("flex", "pip"))
    for s in SIDES
}

#: The manipulation chain of the paper: hip (waist) + right arm, base ``pelvis``, tip ``r_hand_tcp``.
#: Named once, in :data:`reachability.maps.MANIPULATION_CHAIN` (the shipped map is built for it).
CHAIN_JOINTS = MANIPULATION_CHAIN.joints
CHAIN_BASE = MANIPULATION_CHAIN.base
CHAIN_TIP = MANIPULATION_CHAIN.tip

#: Hand figures stored in the model as MuJoCo custom numerics (read with :func:`hand_parameters`).
HAND_NUMERICS = ("hand_max_opening", "hand_finger_width", "hand_palm_width", "hand_tcp_depth", "hand_length")
