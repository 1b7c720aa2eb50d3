"""One scripted step through the balancing controller's contact plan (no footstep planner, no DCM).

The walking-ready controller's reference scenario, used by its test (tests/test_controller.py) and
by the walking case of benchmarks/bench_controller_speed.py: shift the CoM over one sole while the
other foot's load ramps to zero, lift that foot, hold it, move it forward, lower it until the
controller detects the touchdown (force and height), let it settle at a small load, and shift the
CoM back between the feet while its load ramps up with the shift (the planned load shares follow
the CoM). Every phase uses minimum-jerk profiles with their velocity and acceleration as
feedforward (``Targets.com_vel``, ``Targets.com_acc``, ``FootTarget.twist``).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from controllers import FootTarget, Targets
from toro_envs.wbc import WholeBodyControl


@dataclass(frozen=True)
class StepScript:
    """Timing and geometry of :func:`single_step` [s, m].

    Attributes:
        swing: index of the stepping foot in the controller's feet (0 right, 1 left).
        shift_time: CoM shift over the stance sole (and back at the end).
        unload_from: fraction of the shift after which the swing foot's load ramps to zero (0: it
            follows the CoM shift from the start; with the defaults no tick of the step then needs
            piqp, see benchmarks/bench_controller_speed.py).
        lift_time, hold_time, move_time, land_time: swing phases (lift, hold, move forward, lower).
        load_time: time the landed foot stays at ``min_load`` after its touchdown, before the CoM
            shifts back (its load then follows the shift from ``min_load`` to 1).
        settle_time: standing at the end.
        lift_height: swing clearance; step_length: forward step.
        land_depth: the lowering target's depth below the sole's start height, so that the foot
            compliance presses it onto the ground with the touchdown force.
        min_load: load bound of the landing foot until its touchdown is detected (above zero, so it
            can enter the wrench distribution). The minimum normal force follows the load ramps
            (``ContactModel.f_min`` times the ramp), so that the unloading foot may carry less.
        max_land_time: the landing phase ends in an error if no touchdown comes by then.
    """

    swing: int = 0
    shift_time: float = 2.5
    unload_from: float = 0.0
    lift_time: float = 0.5
    hold_time: float = 1.0
    move_time: float = 1.0
    land_time: float = 0.6
    load_time: float = 0.4
    settle_time: float = 1.0
    lift_height: float = 0.05
    step_length: float = 0.10
    land_depth: float = 0.015
    min_load: float = 0.02
    max_land_time: float = 3.0


@dataclass
class StepTick:
    """What :func:`single_step` yields every physics step: the phase name and the targets."""

    phase: str
    targets: Targets


def min_jerk(s: float) -> tuple[float, float, float]:
    """Minimum-jerk profile at s in [0, 1] (clipped): value, d/ds and d^2/ds^2."""
    s = min(max(s, 0.0), 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4, 60 * s - 180 * s**2 + 120 * s**3


def single_step(wbc: WholeBodyControl, hold: Targets, script: StepScript = StepScript()) -> Iterator[StepTick]:
    """The targets of one scripted step, tick by tick; the caller steps ``wbc`` with each.

    Args:
        wbc: the controlled robot, standing on both feet.
        hold: targets that hold the current stance (:meth:`WholeBodyControl.hold_targets`); the
            hands and posture keep theirs throughout.
        script: timing and geometry.

    Raises:
        RuntimeError: the lowered foot never touched down within ``max_land_time``.
    """
    dt, ctrl, sw = wbc.dt, wbc.controller, script.swing
    f_min = ctrl.config.contact.f_min  # lowered with the load: the unloading foot may carry less
    st = 1 - sw
    soles = [wbc.data.site(s) for s in wbc.controller.config.feet]
    start = np.eye(4)
    start[:3, :3], start[:3, 3] = soles[sw].xmat.reshape(3, 3), soles[sw].xpos
    com0 = hold.com.copy()
    com, vel, acc = com0.copy(), np.zeros(3), np.zeros(3)
    targets = replace(hold, com=com, com_vel=vel, com_acc=acc)
    pose, twist = start.copy(), np.zeros(6)

    def feet(**swing_foot) -> tuple[FootTarget, ...]:
        out = [FootTarget(), FootTarget()]
        out[sw] = FootTarget(**swing_foot)
        return tuple(out)

    def com_move(a: np.ndarray, b: np.ndarray, time: float, total: float) -> None:
        s, ds, dds = min_jerk(time / total)
        com[:], vel[:], acc[:] = a + (b - a) * s, (b - a) * ds / total, (b - a) * dds / total**2

    def ticks(total: float) -> range:
        return range(round(total / dt))

    over = np.array([soles[st].xpos[0], soles[st].xpos[1], com0[2]])
    for k in ticks(script.shift_time):
        com_move(com0, over, k * dt, script.shift_time)
        ramp = min_jerk((k * dt / script.shift_time - script.unload_from) / (1.0 - script.unload_from))[0]
        yield StepTick("shift", replace(targets, feet=feet(load=1.0 - ramp, f_min=f_min * (1.0 - ramp))))
    vel[:], acc[:] = 0.0, 0.0
    for phase, total, goal in (("lift", script.lift_time, start[:3, 3] + (0, 0, script.lift_height)),
                               ("hold", script.hold_time, None),
                               ("move", script.move_time, start[:3, 3] + (script.step_length, 0, script.lift_height))):
        begin = pose[:3, 3].copy()
        for k in ticks(total):
            if goal is not None:
                s, ds, _ = min_jerk(k * dt / total)
                pose[:3, 3], twist[:3] = begin + (goal - begin) * s, (goal - begin) * ds / total
            yield StepTick(phase, replace(targets, feet=feet(swing=True, load=0.0, pose=pose, twist=twist)))
        twist[:] = 0.0
    begin = pose[:3, 3].copy()
    goal = begin.copy()
    goal[2] = start[2, 3] - script.land_depth
    landed_at = None
    for k in ticks(script.max_land_time):
        s, ds, _ = min_jerk(k * dt / script.land_time)
        pose[:3, 3], twist[:3] = begin + (goal - begin) * s, (goal - begin) * ds / script.land_time
        if landed_at is None and ctrl.last_in_qp[sw]:
            landed_at = k
        if landed_at is not None and (k - landed_at) * dt >= script.load_time:
            break
        yield StepTick("land", replace(targets, feet=feet(load=script.min_load, f_min=0.0, pose=pose, twist=twist)))
    else:
        raise RuntimeError(f"the lowered foot did not touch down within {script.max_land_time} s")
    twist[:] = 0.0
    mid = np.array([(soles[0].xpos[0] + soles[1].xpos[0]) / 2, (soles[0].xpos[1] + soles[1].xpos[1]) / 2, com0[2]])
    for k in ticks(script.shift_time):
        com_move(over, mid, k * dt, script.shift_time)
        ramp = min_jerk(k * dt / script.shift_time)[0]
        load = script.min_load + (1.0 - script.min_load) * ramp
        yield StepTick("shift back", replace(targets, feet=feet(load=load, f_min=f_min * ramp)))
    vel[:], acc[:] = 0.0, 0.0
    for _ in ticks(script.settle_time):
        yield StepTick("settle", replace(targets, feet=feet()))
