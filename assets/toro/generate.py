"""Writes ``toro.xml`` from the figures of TORO_SPEC.md (derivation step 2 of README.md).

The model is mirrored left/right and has ten fingers, so it is generated rather than typed, to keep
the two sides exactly symmetric. ``toro.xml`` is committed; edit this file and re-run it
(``python assets/toro/generate.py``), then run ``python assets/toro/generate.py --keyframe`` to
re-solve the ``stand`` keyframe. It imports nothing of the project: it is a derivation record.

Conventions: x forward, y left, z up; angles in radians; every joint carries its own range,
armature, damping (no joint defaults) so that pinocchio's MJCF parser reads exactly what MuJoCo
uses.
"""

from __future__ import annotations

import argparse
import math
import xml.etree.ElementTree as ET
from pathlib import Path

HERE = Path(__file__).resolve().parent

# --- figures from TORO_SPEC.md (see README.md, provenance table) -----------------------------
# Legs: offsets relative to the parent joint, for the RIGHT side (y < 0 is outward).
LEG = [
    # name,          axis,      offset (x, y, z) from parent joint,  range,  torque, speed, mass
    ("hip_roll", (1, 0, 0), (0.0, -0.100, -0.1255), (-1.571, 0.785), 176, 1.92, 3.16),
    ("hip_pitch", (0, 1, 0), (0.0, -0.035, -0.120), (-2.007, 1.571), 100, 2.74, 2.63),
    ("thigh_rot", (0, 0, 1), (0.0, 0.0, 0.0), (-2.094, 2.094), 100, 2.74, 2.62),
    ("knee", (0, 1, 0), (0.0, 0.0, -0.3999), (-1.833, 1.833), 165, 3.07, 5.74),
    ("ankle_roll", (1, 0, 0), (0.0, 0.022, -0.400), (-0.340, 0.340), 50, 2.09, 0.39),
    ("ankle_pitch", (0, 1, 0), (0.0, 0.0, -0.020), (-0.78, 0.78), 165, 3.07, 1.42),
]
# Arm, RIGHT side. The first shoulder axis is the y axis tilted 60 deg about x (TORO_SPEC.md);
# the remaining axes are given with the arm hanging straight down (zero configuration).
_T = math.radians(60.0)
ARM = [
    ("shoulder_pitch", (0.0, math.cos(_T), math.sin(_T)), (0.0, -0.259, 0.355), (-2.094, 2.094),
     100, 1.71, 2.62),
    ("shoulder_abd", (-1, 0, 0), (0.0, 0.0, 0.0), (-0.262, 3.142), 100, 1.71, 1.10),
    ("upperarm_rot", (0, 0, 1), (0.0, 0.0, 0.0), (-1.833, 1.833), 40, 2.27, 2.36),
    ("elbow", (0, -1, 0), (0.0, 0.0, -0.3129), (0.0, 2.583), 40, 2.27, 0.72),
    ("forearm_rot", (0, 0, 1), (0.0, 0.0, 0.0), (-2.531, 2.060), 40, 2.27, 2.21),
    # wrist link 0.29 kg + 0.1 kg end-effector flange
    ("wrist", (1, 0, 0), (0.0, 0.0, -0.3059), (-1.833, 1.833), 40, 2.27, 0.39),
]
FLANGE = 0.056  # wrist axis to flange [m]

# Reflected rotor inertia of the harmonic-drive joints [kg m^2] (estimate; TORO_SPEC.md measured
# that >= 0.02 stops the distal joints chattering at 1 ms) and viscous joint friction [N m s/rad].
ARMATURE = {"hip_roll": 0.2, "hip_pitch": 0.2, "thigh_rot": 0.15, "knee": 0.2, "ankle_roll": 0.1,
            "ankle_pitch": 0.15, "waist": 0.2, "shoulder_pitch": 0.1, "shoulder_abd": 0.1,
            "upperarm_rot": 0.05, "elbow": 0.05, "forearm_rot": 0.03, "wrist": 0.03}
DAMPING = {"hip_roll": 1.0, "hip_pitch": 1.0, "thigh_rot": 1.0, "knee": 1.0, "ankle_roll": 0.5,
           "ankle_pitch": 0.5, "waist": 1.0, "shoulder_pitch": 0.5, "shoulder_abd": 0.5,
           "upperarm_rot": 0.3, "elbow": 0.3, "forearm_rot": 0.2, "wrist": 0.2}

# Link inertials (right side) as (CoM offset in the body frame, box extents for the inertia).
LEG_INERTIA = {
    "hip_roll": ((0.0, -0.018, -0.06), (0.12, 0.10, 0.14)),
    "hip_pitch": ((0.0, 0.0, 0.0), (0.12, 0.12, 0.12)),
    "thigh_rot": ((0.0, 0.0, -0.20), (0.11, 0.11, 0.36)),
    "knee": ((0.0, 0.0, -0.17), (0.11, 0.11, 0.38)),
    "ankle_roll": ((0.0, 0.0, -0.01), (0.06, 0.06, 0.04)),
    "ankle_pitch": ((0.03, 0.0, -0.055), (0.20, 0.10, 0.05)),
}
ARM_INERTIA = {
    "shoulder_pitch": ((0.0, -0.02, 0.0), (0.10, 0.10, 0.12)),
    "shoulder_abd": ((0.0, 0.0, -0.03), (0.09, 0.09, 0.09)),
    "upperarm_rot": ((0.0, 0.0, -0.17), (0.09, 0.09, 0.26)),
    "elbow": ((0.0, 0.0, -0.04), (0.08, 0.08, 0.08)),
    "forearm_rot": ((0.0, 0.0, -0.14), (0.08, 0.08, 0.24)),
    "wrist": ((0.0, 0.0, -0.03), (0.06, 0.06, 0.05)),
}
PELVIS_MASS, TRUNK_MASS, NECK_MASS, HEAD_MASS = 5.62, 17.34, 0.40, 1.28
WAIST_Z = 0.05  # waist axis above the pelvis origin [m] (estimate: makes the height 1.74 m)

# Hand: i-limb-like, 0.5 kg. H frame: x distal, z palm normal, y = z x x, origin at the wrist axis.
PALM = dict(x0=FLANGE, length=0.100, width=0.085, thickness=0.030, mass=0.35)
TCP_DEPTH = 0.04  # palm surface to the grasp centre along z_H [m]
TCP_X = FLANGE + 0.065
FINGERS = [  # name, y in H (right hand; the thumb side is -y), proximal, distal length [m]
    ("index", -0.0285, 0.045, 0.035),
    ("middle", -0.0095, 0.048, 0.037),
    ("ring", 0.0095, 0.045, 0.035),
    ("little", 0.0285, 0.038, 0.030),
]
# The open thumb leans back by `tilt` so that it does not reach past the TCP along the approach (a
# top grasp of a small object would put it into the table) and the opening reaches HAND_MAX_OPENING.
THUMB = dict(pos=(FLANGE + 0.004, -0.032, 0.015), prox=0.040, dist=0.030, tilt=-1.0, flex_max=1.8, pip_ratio=0.5)
PHALANX_MASS = 0.015
FINGER_RADIUS = 0.009
HAND_MAX_OPENING = 0.11
FINGER_TORQUE, THUMB_TORQUE = 1.2, 1.5  # [N m] at the flexion joint (about 100 N power grip)
FINGER_SPEED = 2.0  # [rad/s]: full close of 1.6 rad in about 0.8 s

NECK_POS = (0.055, 0.0, 0.351)  # above the waist axis
SHOULDER_Y = 0.259


def fmt(v) -> str:
    if isinstance(v, (int, float)):
        v = [v]
    return " ".join(f"{x:.6g}" if abs(x) > 1e-12 else "0" for x in v)


def mirror_pos(p, side):
    return (p[0], p[1] if side == "r" else -p[1], p[2])


def mirror_axis(a, side):
    # A rotation axis is an axial vector: mirroring across the x-z plane maps (x, y, z) -> (-x, y, -z),
    # which keeps the meaning of the ranges (positive = the same motion on both sides).
    return tuple(a) if side == "r" else (-a[0], a[1], -a[2])


def box_inertia(mass, ext):
    x, y, z = ext
    return (mass * (y * y + z * z) / 12.0, mass * (x * x + z * z) / 12.0, mass * (x * x + y * y) / 12.0)


def inertial(body, pos, mass, ext):
    ET.SubElement(body, "inertial", pos=fmt(pos), mass=fmt(mass), diaginertia=fmt(box_inertia(mass, ext)))


def joint(body, name, axis, rng, key):
    ET.SubElement(body, "joint", name=name, axis=fmt(axis), range=fmt(rng),
                  armature=fmt(ARMATURE[key]), damping=fmt(DAMPING[key]))


def geom(body, cls, **kw):
    ET.SubElement(body, "geom", {"class": cls, **{k: fmt(v) if not isinstance(v, str) else v
                                                  for k, v in kw.items()}})


def capsule(body, p0, p1, r, name=None, collide=True, material="toro_dark"):
    kw = dict(type="capsule", fromto=fmt(tuple(p0) + tuple(p1)), size=fmt(r))
    geom(body, "visual", material=material, **kw)
    if collide:
        if name:
            kw["name"] = name
        geom(body, "collision", **kw)


def chain_links(parent, side, table, inertias, actuators, speeds):
    """Builds a serial chain from a data-sheet table (mirrored for the left side); yields
    (joint name, body) per link so the caller can add the link's geoms."""
    body = parent
    for name, axis, off, rng, torque, speed, mass in table:
        jn = f"{side}_{name}"
        body = ET.SubElement(body, "body", name=f"{side}_{name}_link", pos=fmt(mirror_pos(off, side)))
        com, ext = inertias[name]
        inertial(body, mirror_pos(com, side), mass, ext)
        joint(body, jn, mirror_axis(axis, side), rng, name)
        actuators.append((jn, torque))
        speeds.append((jn, speed))
        yield name, body


def add_leg(parent, side, actuators, sensors, speeds):
    for name, body in chain_links(parent, side, LEG, LEG_INERTIA, actuators, speeds):
        if name == "hip_roll":
            geom(body, "visual", type="box", size="0.05 0.045 0.06", pos=fmt(mirror_pos((0, -0.018, -0.06),
                                                                                  side)), material="toro_grey")
        elif name == "thigh_rot":
            capsule(body, (0, 0, -0.02), (0, 0, -0.36), 0.06, name=f"{side}_thigh_col",
                    material="toro_grey")
        elif name == "knee":
            capsule(body, (0, 0, -0.02), (0, 0, -0.37), 0.05, name=f"{side}_shank_col",
                    material="toro_grey")
        elif name == "ankle_pitch":
            body.set("name", f"{side}_foot")
            geom(body, "visual", type="box", size="0.1 0.05 0.02", pos="0.04 0 -0.06", material="toro_dark")
            geom(body, "foot", name=f"{side}_foot_col", type="box", size="0.1 0.05 0.02", pos="0.04 0 -0.06")
            ET.SubElement(body, "site", name=f"{side}_sole", pos="0.04 0 -0.08", size="0.01",
                          group="4")
            for tag, dx, dy in (("fl", 0.1, 0.05), ("fr", 0.1, -0.05), ("bl", -0.1, 0.05),
                                ("br", -0.1, -0.05)):
                ET.SubElement(body, "site", name=f"{side}_sole_{tag}", pos=fmt((0.04 + dx, dy, -0.08)),
                              size="0.005", group="4")
            ET.SubElement(body, "site", name=f"{side}_ankle_ft", pos="0 0 0", size="0.01", group="4")
            sensors.append(("force", f"{side}_ankle_force", f"{side}_ankle_ft"))
            sensors.append(("torque", f"{side}_ankle_torque", f"{side}_ankle_ft"))


def hand_quat(side):
    # H axes expressed in the wrist body (arm hanging): x_H down, z_H toward the body midline.
    xh = (0.0, 0.0, -1.0)
    zh = (0.0, 1.0, 0.0) if side == "r" else (0.0, -1.0, 0.0)
    yh = (zh[1] * xh[2] - zh[2] * xh[1], zh[2] * xh[0] - zh[0] * xh[2], zh[0] * xh[1] - zh[1] * xh[0])
    r = [[xh[i], yh[i], zh[i]] for i in range(3)]
    return mat_to_quat(r)


def mat_to_quat(r):
    tr = r[0][0] + r[1][1] + r[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        return ((0.25 * s), (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s)
    i = max(range(3), key=lambda k: r[k][k])
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1.0 + r[i][i] - r[j][j] - r[k][k]) * 2
    q = [0.0, 0.0, 0.0, 0.0]
    q[0] = (r[k][j] - r[j][k]) / s
    q[1 + i] = 0.25 * s
    q[1 + j] = (r[j][i] + r[i][j]) / s
    q[1 + k] = (r[k][i] + r[i][k]) / s
    return tuple(q)


def add_hand(wrist, side, actuators, equalities, speeds):
    # Inside the hand frame H the left hand is the mirror image across the x-z plane of H.
    hand = ET.SubElement(wrist, "body", name=f"{side}_hand", pos="0 0 0", quat=fmt(hand_quat(side)))
    sy = 1.0 if side == "r" else -1.0
    p = PALM
    cx = p["x0"] + p["length"] / 2
    inertial(hand, (cx, 0, 0), p["mass"], (p["length"], p["width"], p["thickness"]))
    half = (p["length"] / 2, p["width"] / 2, p["thickness"] / 2)
    geom(hand, "visual", type="box", size=fmt(half), pos=fmt((cx, 0, 0)), material="toro_hand")
    geom(hand, "collision", name=f"{side}_palm_col", type="box", size=fmt(half), pos=fmt((cx, 0, 0)))
    geom(hand, "finger", name=f"{side}_palm_pad", type="box",
         size=fmt((half[0] * 0.8, half[1] * 0.8, 0.002)), pos=fmt((cx, 0, half[2])))
    ET.SubElement(hand, "site", name=f"{side}_hand_tcp",
                  pos=fmt((TCP_X, 0, half[2] + TCP_DEPTH)), size="0.008", group="4")
    ET.SubElement(hand, "site", name=f"{side}_flange", pos=fmt((FLANGE, 0, 0)), size="0.008", group="4")
    flex_axis = (0, -1, 0)  # fingertips toward +z_H; unchanged by the mirror (axial vector)
    for name, y, lp, ld in FINGERS:
        prox = ET.SubElement(hand, "body", name=f"{side}_{name}_prox",
                             pos=fmt((p["x0"] + p["length"], sy * y, 0.004)))
        inertial(prox, (lp / 2, 0, 0), PHALANX_MASS, (lp, 0.018, 0.018))
        ET.SubElement(prox, "joint", name=f"{side}_{name}_flex", axis=fmt(flex_axis), range="0 1.6",
                      armature="0.002", damping="0.02")
        capsule(prox, (0, 0, 0), (lp, 0, 0), FINGER_RADIUS, name=f"{side}_{name}_prox_col",
                material="toro_hand")
        prox.findall("geom")[-1].set("class", "finger")
        dist = ET.SubElement(prox, "body", name=f"{side}_{name}_dist", pos=fmt((lp, 0, 0)))
        inertial(dist, (ld / 2, 0, 0), PHALANX_MASS, (ld, 0.016, 0.016))
        ET.SubElement(dist, "joint", name=f"{side}_{name}_pip", axis=fmt(flex_axis), range="0 1.6",
                      armature="0.002", damping="0.02")
        capsule(dist, (0, 0, 0), (ld, 0, 0), FINGER_RADIUS * 0.9, name=f"{side}_{name}_dist_col",
                material="toro_hand")
        dist.findall("geom")[-1].set("class", "finger")
        actuators.append((f"{side}_{name}_flex", None))
        equalities.append((f"{side}_{name}_pip", f"{side}_{name}_flex", 1.0))
        speeds.append((f"{side}_{name}_flex", FINGER_SPEED))
    # Thumb: base at the proximal end of the palm, opposing the fingers along x_H.
    t = THUMB
    base = ET.SubElement(hand, "body", name=f"{side}_thumb_base",
                         pos=fmt((t["pos"][0], sy * t["pos"][1], t["pos"][2])))
    inertial(base, (0, 0, 0.01), PHALANX_MASS, (0.02, 0.02, 0.02))
    ET.SubElement(base, "joint", name=f"{side}_thumb_rot", axis=fmt((sy, 0, 0)), range="0 1.4",
                  armature="0.002", damping="0.02")
    prox = ET.SubElement(base, "body", name=f"{side}_thumb_prox", pos="0 0 0",
                         quat=fmt((math.cos(t["tilt"] / 2), 0, math.sin(t["tilt"] / 2), 0)))
    inertial(prox, (0, 0, t["prox"] / 2), PHALANX_MASS, (0.018, 0.018, t["prox"]))
    ET.SubElement(prox, "joint", name=f"{side}_thumb_flex", axis="0 1 0", range=fmt((0, t["flex_max"])),
                  armature="0.002", damping="0.02")
    capsule(prox, (0, 0, 0), (0, 0, t["prox"]), FINGER_RADIUS * 1.1, name=f"{side}_thumb_prox_col",
            material="toro_hand")
    prox.findall("geom")[-1].set("class", "finger")
    dist = ET.SubElement(prox, "body", name=f"{side}_thumb_dist", pos=fmt((0, 0, t["prox"])))
    inertial(dist, (0, 0, t["dist"] / 2), PHALANX_MASS, (0.016, 0.016, t["dist"]))
    ET.SubElement(dist, "joint", name=f"{side}_thumb_pip", axis="0 1 0",
                  range=fmt((0, t["flex_max"] * t["pip_ratio"])),
                  armature="0.002", damping="0.02")
    capsule(dist, (0, 0, 0), (0, 0, t["dist"]), FINGER_RADIUS, name=f"{side}_thumb_dist_col",
            material="toro_hand")
    dist.findall("geom")[-1].set("class", "finger")
    actuators.insert(len(actuators) - 4, (f"{side}_thumb_rot", None))
    actuators.insert(len(actuators) - 4, (f"{side}_thumb_flex", None))
    equalities.append((f"{side}_thumb_pip", f"{side}_thumb_flex", t["pip_ratio"]))
    speeds.append((f"{side}_thumb_rot", FINGER_SPEED))
    speeds.append((f"{side}_thumb_flex", FINGER_SPEED))


def add_arm(torso, side, actuators, equalities, sensors, speeds):
    for name, body in chain_links(torso, side, ARM, ARM_INERTIA, actuators, speeds):
        if name == "shoulder_pitch":
            geom(body, "visual", type="sphere", size="0.06", material="toro_grey")
        elif name == "upperarm_rot":
            capsule(body, (0, 0, -0.03), (0, 0, -0.28), 0.05, name=f"{side}_upperarm_col",
                    material="toro_grey")
        elif name == "forearm_rot":
            capsule(body, (0, 0, -0.03), (0, 0, -0.28), 0.045, name=f"{side}_forearm_col",
                    material="toro_grey")
        elif name == "wrist":
            capsule(body, (0, 0, 0.0), (0, 0, -FLANGE), 0.035, collide=False)
            add_hand(body, side, actuators, equalities, speeds)


def build() -> ET.ElementTree:
    root = ET.Element("mujoco", model="toro")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep="0.001", integrator="implicitfast", cone="elliptic",
                  impratio="10")
    custom = ET.SubElement(root, "custom")
    for name, val in (("hand_max_opening", HAND_MAX_OPENING), ("hand_finger_width", 2 * FINGER_RADIUS),
                      ("hand_palm_width", PALM["width"]), ("hand_tcp_depth", TCP_DEPTH),
                      ("hand_length", PALM["length"] + 0.090)):
        ET.SubElement(custom, "numeric", name=name, data=fmt(val))
    default = ET.SubElement(root, "default")
    d_vis = ET.SubElement(default, "default", {"class": "visual"})
    ET.SubElement(d_vis, "geom", contype="0", conaffinity="0", group="2", density="0")
    # Robot collision geoms collide with the world (contype/conaffinity 1) but not with each other.
    d_col = ET.SubElement(default, "default", {"class": "collision"})
    ET.SubElement(d_col, "geom", contype="2", conaffinity="1", group="3", density="0", rgba="0.8 0.3 0.3 0.4",
                  friction="0.8 0.02 0.001")
    d_foot = ET.SubElement(d_col, "default", {"class": "foot"})
    ET.SubElement(d_foot, "geom", friction="1.0 0.02 0.001", condim="3")
    d_fin = ET.SubElement(d_col, "default", {"class": "finger"})
    ET.SubElement(d_fin, "geom", friction="1.5 0.02 0.001", condim="4", solref="0.004 1",
                  solimp="0.95 0.99 0.001")
    asset = ET.SubElement(root, "asset")
    for name, rgba in (("toro_grey", "0.75 0.76 0.78 1"), ("toro_dark", "0.25 0.27 0.3 1"),
                       ("toro_hand", "0.35 0.33 0.32 1"), ("toro_blue", "0.2 0.35 0.6 1")):
        ET.SubElement(asset, "material", name=name, rgba=rgba)

    world = ET.SubElement(root, "worldbody")
    pelvis = ET.SubElement(world, "body", name="pelvis", pos="0 0 1.09")
    ET.SubElement(pelvis, "freejoint", name="root")
    inertial(pelvis, (0, 0, 0), PELVIS_MASS, (0.18, 0.30, 0.16))
    geom(pelvis, "visual", type="box", size="0.09 0.15 0.07", material="toro_blue")
    geom(pelvis, "collision", name="pelvis_col", type="box", size="0.09 0.15 0.07")
    ET.SubElement(pelvis, "site", name="imu_pelvis", pos="0 0 0", size="0.01", group="4")
    actuators, equalities, sensors, speeds = [], [], [], []
    for side in ("r", "l"):
        add_leg(pelvis, side, actuators, sensors, speeds)

    torso = ET.SubElement(pelvis, "body", name="torso", pos=fmt((0, 0, WAIST_Z)))
    inertial(torso, (-0.02, 0, 0.19), TRUNK_MASS, (0.22, 0.40, 0.40))
    joint(torso, "waist", (0, 0, 1), (-2.094, 2.094), "waist")
    actuators.append(("waist", 100))
    speeds.append(("waist", 2.74))
    geom(torso, "visual", type="box", size="0.11 0.2 0.17", pos="-0.02 0 0.2", material="toro_blue")
    geom(torso, "collision", name="torso_col", type="box", size="0.11 0.2 0.17", pos="-0.02 0 0.2")
    ET.SubElement(torso, "site", name="imu_torso", pos="0 0 0.25", size="0.01", group="4")
    neck = ET.SubElement(torso, "body", name="neck", pos=fmt(NECK_POS))
    inertial(neck, (0, 0, 0.03), NECK_MASS, (0.06, 0.06, 0.06))
    ET.SubElement(neck, "joint", name="neck_yaw", axis="0 0 1", range="-1.571 1.571", armature="0.01",
                  damping="0.2")
    head = ET.SubElement(neck, "body", name="head", pos="0 0 0.06")
    inertial(head, (0.02, 0, 0.06), HEAD_MASS, (0.16, 0.14, 0.18))
    ET.SubElement(head, "joint", name="neck_pitch", axis="0 1 0", range="-0.524 1.571", armature="0.01",
                  damping="0.2")
    geom(head, "visual", type="box", size="0.08 0.07 0.065", pos="0.02 0 0.065", material="toro_grey")
    geom(head, "collision", name="head_col", type="box", size="0.08 0.07 0.065", pos="0.02 0 0.065")
    # Asus Xtion in the forehead: MuJoCo cameras look along -z with y up; here along +x.
    ET.SubElement(head, "camera", name="head_rgbd", pos="0.1 0 0.07", xyaxes="0 -1 0 0 0 1", fovy="45",
                  resolution="320 240")
    ET.SubElement(head, "site", name="head_rgbd_site", pos="0.1 0 0.07", size="0.01", group="4",
                  xyaxes="0 -1 0 0 0 1")
    ET.SubElement(head, "site", name="imu_head", pos="0 0 0.05", size="0.01", group="4")
    for side in ("r", "l"):
        add_arm(torso, side, actuators, equalities, sensors, speeds)

    # Torque drives on the 25 body joints, position servos on the neck (TORO's neck has no torque
    # drives) and on the finger motors (i-limb motors are position-like, limited in torque).
    act = ET.SubElement(root, "actuator")
    for jn, torque in actuators:
        if torque is not None:
            ET.SubElement(act, "motor", name=jn, joint=jn, ctrlrange=fmt((-torque, torque)))
    for jn, kp, kv, f in (("neck_yaw", 40, 1.5, 8.4), ("neck_pitch", 40, 1.5, 8.4)):
        ET.SubElement(act, "position", name=jn, joint=jn, kp=fmt(kp), kv=fmt(kv), forcerange=fmt((-f, f)),
                      ctrlrange="-1.571 1.571" if jn == "neck_yaw" else "-0.524 1.571")
    for jn, torque in actuators:
        if torque is None:
            f = THUMB_TORQUE if "thumb" in jn else FINGER_TORQUE
            hi = 1.4 if jn.endswith("thumb_rot") else (THUMB["flex_max"] if "thumb" in jn else 1.6)
            ET.SubElement(act, "position", name=jn, joint=jn, kp="4", kv="0.15",
                          forcerange=fmt((-f, f)), ctrlrange=fmt((0, hi)))
    eq = ET.SubElement(root, "equality")
    for j1, j2, ratio in equalities:
        # Underactuated finger: the distal joint follows the proximal one (fingers 1:1, thumb 1:2).
        ET.SubElement(eq, "joint", joint1=j1, joint2=j2, polycoef=fmt((0, ratio, 0, 0, 0)), solref="0.005 1")
    sens = ET.SubElement(root, "sensor")
    for site in ("imu_torso", "imu_head"):
        pre = site.replace("imu_", "")
        ET.SubElement(sens, "accelerometer", name=f"{pre}_acc", site=site)
        ET.SubElement(sens, "gyro", name=f"{pre}_gyro", site=site)
        ET.SubElement(sens, "framequat", name=f"{pre}_quat", objtype="site", objname=site)
    for kind, name, site in sensors:
        ET.SubElement(sens, kind, name=name, site=site)
    for name, speed in speeds:
        ET.SubElement(custom, "numeric", name=f"vmax_{name}", data=fmt(speed))
    return ET.ElementTree(root)


def write(path: Path, keyframe_qpos=None) -> None:
    tree = build()
    root = tree.getroot()
    if keyframe_qpos is not None:
        kf = ET.SubElement(root, "keyframe")
        ET.SubElement(kf, "key", name="stand", qpos=fmt(keyframe_qpos))
    ET.indent(tree, space="  ")
    header = ("<!-- TORO (DLR) humanoid, written from TORO_SPEC.md by generate.py: do not edit by hand;\n"
              "     edit generate.py and re-run it. Provenance in README.md. -->\n")
    path.write_text(header + ET.tostring(root, encoding="unicode") + "\n")


def solve_stand():
    """Bent-knee stand: pelvis 1.09 m above flat soles, CoM over the middle of the feet."""
    import mujoco
    import numpy as np
    from scipy.optimize import least_squares

    m = mujoco.MjModel.from_xml_path(str(HERE / "toro.xml"))
    d = mujoco.MjData(m)
    adr = {m.joint(i).name: m.jnt_qposadr[i] for i in range(m.njnt)}
    arm = {"shoulder_pitch": 0.05, "shoulder_abd": 0.15, "upperarm_rot": 0.0, "elbow": 0.3,
           "forearm_rot": 0.0, "wrist": 0.0}

    def pose(x):
        hip, knee, px = x
        q = m.qpos0.copy()
        q[0:3] = (px, 0.0, 1.09)
        q[3:7] = (1, 0, 0, 0)
        for s in ("r", "l"):
            q[adr[f"{s}_hip_pitch"]] = hip
            q[adr[f"{s}_knee"]] = knee
            q[adr[f"{s}_ankle_pitch"]] = -(hip + knee)
            for k, v in arm.items():
                q[adr[f"{s}_{k}"]] = v
        return q

    def residual(x):
        d.qpos[:] = pose(x)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        soles = [d.site(f"{s}_sole").xpos for s in ("r", "l")]
        mid = 0.5 * (soles[0] + soles[1])
        return [soles[0][2], d.subtree_com[1][0] - mid[0], mid[0]]

    sol = least_squares(residual, [-0.3, 0.6, 0.0])
    q = pose(sol.x)
    hip, knee, px = sol.x
    print(f"stand: hip {hip:.4f} knee {knee:.4f} pelvis_x {px:.4f} residual {residual(sol.x)}")
    return np.asarray(q)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keyframe", action="store_true", help="solve and write the stand keyframe")
    args = ap.parse_args()
    out = HERE / "toro.xml"
    write(out)
    if args.keyframe:
        write(out, solve_stand())
    print(f"wrote {out}")
