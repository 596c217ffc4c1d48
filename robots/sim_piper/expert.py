"""The simulator's privileged scripted expert: plans grasps from true object poses, served as a VLA plugin."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from afi_bt.kinematics.piper_description import (
    FLANGE_TO_TCP_M,
    GRIPPER_MAX_OPENING_M,
    PIPER_DH,
    PIPER_JOINT_LIMITS_RAD,
    dh_link_transform,
)
from afi_bt.robots.sim_piper.model import matrix_from_quat, rot_z
from afi_bt.robots.sim_piper.tasks import SceneSpec
from afi_bt.types import ACTION_DIM, FloatArray, Observation

# -- kinematics (numpy, from the same DH table as the model) -------------------------------------------------


def _fixed_link_transforms() -> FloatArray:
    """(6, 4, 4) constant parts A_i of the DH links, T_i(q) = A_i RotZ(q) (RotZ commutes with TransZ)."""
    return np.stack([dh_link_transform(link, 0.0) for link in PIPER_DH])


_LINKS = _fixed_link_transforms()


def tcp_frames(q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """TCP pose (4x4), joint origins (6, 3) and joint axes (6, 3) in the base frame at joints `q` (6,)."""
    pose = np.eye(4)
    origins = np.empty((6, 3))
    axes = np.empty((6, 3))
    cos, sin = np.cos(q), np.sin(q)
    for i in range(6):
        m = pose @ _LINKS[i]
        # Post-multiplying by RotZ(q) mixes only the first two columns.
        c0 = m[:, 0].copy()
        m[:, 0] = cos[i] * c0 + sin[i] * m[:, 1]
        m[:, 1] = -sin[i] * c0 + cos[i] * m[:, 1]
        pose = m
        origins[i] = pose[:3, 3]
        axes[i] = pose[:3, 2]
    tcp = pose.copy()
    tcp[:3, 3] = pose[:3, 3] + FLANGE_TO_TCP_M * pose[:3, 2]
    return tcp, origins, axes


def tcp_pose(q: FloatArray) -> FloatArray:
    """TCP pose (4x4) in the base frame."""
    return tcp_frames(q)[0]


def _rotation_error(target: FloatArray, current: FloatArray) -> FloatArray:
    """Axis-angle vector (3,) rotating `current` onto `target` (both 3x3, base frame)."""
    r = target @ current.T
    angle = math.acos(max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0)))
    if angle < 1e-9:
        return np.zeros(3)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    norm = np.linalg.norm(axis)
    if norm < 1e-9 and angle > math.pi / 2:
        # A half turn: the axis is the eigenvector of r with eigenvalue 1.
        w, v = np.linalg.eigh((r + r.T) / 2.0)
        return math.pi * v[:, int(np.argmax(w))]
    if norm < 1e-12:
        return np.zeros(3)
    return axis / norm * angle


def solve_ik(
    target: FloatArray,
    seed: FloatArray,
    iterations: int = 60,
    tolerance_m: float = 5e-4,
    tolerance_rad: float = 5e-3,
    orientation_weight: float = 0.3,
    damping: float = 0.02,
) -> tuple[FloatArray, bool]:
    """Damped-least-squares IK of the TCP pose `target` (4x4), within joint limits, from `seed` (6,).

    Where the limits forbid the exact orientation (the Piper cannot point straight down close above its base:
    joint 5 stops at 1.22 rad), a second solve weights the orientation lightly, so the position is still met
    and the gripper tilts as little as the limits allow; `ok` then reports whether the position was met.
    """
    q, pos_err, rot_err = _dls(
        target, seed, iterations, tolerance_m, tolerance_rad, orientation_weight, damping
    )
    if pos_err < 3 * tolerance_m and rot_err < 3 * tolerance_rad:
        return q, True
    # Lock the wrist rolls (joints 4, 6) at the seed: with joint 5 at its stop they would otherwise spin to
    # shave off a little orientation error.
    locked = np.array([False, False, False, True, False, True])
    q2, pos_err2, rot_err2 = _dls(target, seed, iterations, tolerance_m, 10.0, 0.05, damping, locked)
    return q2, bool(pos_err2 < 3 * tolerance_m and rot_err2 < 1.0)


def _dls(
    target: FloatArray,
    seed: FloatArray,
    iterations: int,
    tolerance_m: float,
    tolerance_rad: float,
    orientation_weight: float,
    damping: float,
    locked: np.ndarray | None = None,
) -> tuple[FloatArray, float, float]:
    q = np.clip(np.asarray(seed, float).copy(), PIPER_JOINT_LIMITS_RAD[:, 0], PIPER_JOINT_LIMITS_RAD[:, 1])
    for _ in range(iterations):
        pose, origins, axes = tcp_frames(q)
        dp = target[:3, 3] - pose[:3, 3]
        dr = _rotation_error(target[:3, :3], pose[:3, :3])
        if np.linalg.norm(dp) < tolerance_m and np.linalg.norm(dr) < tolerance_rad:
            break
        r = pose[:3, 3] - origins
        lin = np.column_stack(
            [
                axes[:, 1] * r[:, 2] - axes[:, 2] * r[:, 1],
                axes[:, 2] * r[:, 0] - axes[:, 0] * r[:, 2],
                axes[:, 0] * r[:, 1] - axes[:, 1] * r[:, 0],
            ]
        )
        jac = np.vstack([lin.T, orientation_weight * axes.T])
        err = np.concatenate([dp, orientation_weight * dr])
        step = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(6), err)
        # Joints at a limit that the step pushes further out are taken out of the solve, so the others
        # make up for them (instead of the clamp silently eating the step).
        lower, upper = PIPER_JOINT_LIMITS_RAD[:, 0], PIPER_JOINT_LIMITS_RAD[:, 1]
        blocked = ((q <= lower + 1e-6) & (step < 0)) | ((q >= upper - 1e-6) & (step > 0))
        if locked is not None:
            blocked |= locked
        if blocked.any():
            jac = jac * ~blocked
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(6), err)
        norm = np.linalg.norm(step)
        if norm > 0.3:
            step *= 0.3 / norm
        q = np.clip(q + step, PIPER_JOINT_LIMITS_RAD[:, 0], PIPER_JOINT_LIMITS_RAD[:, 1])
    pose = tcp_pose(q)
    pos_err = float(np.linalg.norm(target[:3, 3] - pose[:3, 3]))
    rot_err = float(np.linalg.norm(_rotation_error(target[:3, :3], pose[:3, :3])))
    return q, pos_err, rot_err


def top_down(position_m: FloatArray, yaw_rad: float) -> FloatArray:
    """TCP pose pointing straight down, with the fingers' closing axis (flange x) at `yaw_rad` in the table plane.

    At yaw = atan2(y, x) + pi (the arm's natural wrist roll), the closing axis points back at the base.
    """
    pose = np.eye(4)
    # z down; x = (cos yaw, sin yaw, 0); y = z cross x.
    x = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = position_m
    return pose


def natural_yaw(position_m: FloatArray) -> float:
    """The closing-axis yaw of a top-down grasp at joint 6 near zero (the closing axis points at the base)."""
    return math.atan2(position_m[1], position_m[0]) + math.pi


def grasp_yaw(position_m: FloatArray, object_axis_yaw_rad: float) -> float:
    """Closing-axis yaw across an object whose long axis lies at `object_axis_yaw_rad`, nearest the natural one."""
    base = object_axis_yaw_rad + math.pi / 2
    natural = natural_yaw(position_m)
    return base + math.pi * round((natural - base) / math.pi)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _slerp_matrix(a: FloatArray, b: FloatArray, s: float) -> FloatArray:
    """Rotation a fraction `s` of the way from `a` to `b` (about their relative axis)."""
    rotvec = _rotation_error(b, a) * s
    angle = np.linalg.norm(rotvec)
    if angle < 1e-12:
        return a.copy()
    k = rotvec / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    r = np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx
    return r @ a


# -- plans ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Waypoint:
    """One keyframe of a scripted motion.

    Attributes:
        pose: target TCP pose (4x4) in the base frame.
        gripper_m: gripper opening while moving there.
        linear: move in a straight Cartesian line (IK every tick) rather than interpolate the joints.
        hold_ticks: ticks to stay at the pose afterwards (for the servos to settle or the gripper to close).
        speed_m_per_tick: Cartesian speed (a slower descent lands a grasp more precisely).
        label: what this step is ("descend", "close", ...), for plans a person reads.
        exact: the orientation must be met (grasps, placements); otherwise the approach axis may tilt outward
            as far as the joint limits need (the Piper cannot point straight down high above the table).
    """

    pose: FloatArray
    gripper_m: float
    linear: bool = False
    hold_ticks: int = 0
    speed_m_per_tick: float = 0.02
    label: str = ""
    exact: bool = False


@dataclass
class ExpertConfig:
    """Parameters of the scripted expert.

    Attributes:
        chunk_length: H, steps per returned chunk.
        max_joint_step_rad: largest planned joint motion per tick (below the driver's safety limit).
        max_rotation_step_rad: largest planned TCP rotation per tick.
        hover_m: height of the pre-grasp and pre-place poses above their targets.
        lift_m: height above the table the object is carried at.
        close_ticks: ticks the gripper is given to close (or open) before the arm moves on.
        replan_deviation_rad: re-plan from the measured joints when they are this far from the plan (someone
            else moved the arm).
    """

    chunk_length: int = 16
    max_joint_step_rad: float = 0.12
    max_rotation_step_rad: float = 0.12
    hover_m: float = 0.08
    lift_m: float = 0.17
    close_ticks: int = 6
    replan_deviation_rad: float = 0.35

    def __post_init__(self) -> None:
        if self.chunk_length < 1:
            raise ValueError(f"chunk_length must be >= 1 step, got {self.chunk_length}")
        if not 0.0 < self.max_joint_step_rad <= 0.5:
            raise ValueError(f"max_joint_step_rad must be in (0, 0.5] rad, got {self.max_joint_step_rad}")
        if not 0.0 < self.max_rotation_step_rad <= 0.5:
            raise ValueError(
                f"max_rotation_step_rad must be in (0, 0.5] rad, got {self.max_rotation_step_rad}"
            )
        if self.hover_m <= 0.0 or self.lift_m <= 0.0:
            raise ValueError("hover_m and lift_m must be positive heights in m")
        if self.close_ticks < 1:
            raise ValueError(f"close_ticks must be >= 1, got {self.close_ticks}")
        if self.replan_deviation_rad <= 0.0:
            raise ValueError(f"replan_deviation_rad must be positive, got {self.replan_deviation_rad}")


def interpolate(
    q_start: FloatArray, pose_start: FloatArray, waypoints: list[Waypoint], config: ExpertConfig
) -> tuple[FloatArray, list[tuple[str, int]]]:
    """Turn waypoints into per-tick actions (T, 7) from joints `q_start`, and (label, end tick) per waypoint."""
    rows: list[FloatArray] = []
    marks: list[tuple[str, int]] = []
    q = np.asarray(q_start, float).copy()
    pose = pose_start
    for wp in waypoints:
        if not wp.exact:
            wp = replace(wp, pose=reachable_pose(wp.pose, q))
        if wp.linear:
            dist = float(np.linalg.norm(wp.pose[:3, 3] - pose[:3, 3]))
            angle = float(np.linalg.norm(_rotation_error(wp.pose[:3, :3], pose[:3, :3])))
            n = max(1, math.ceil(max(dist / wp.speed_m_per_tick, angle / config.max_rotation_step_rad)))
            q_end, _ = solve_ik(wp.pose, q)
            n = max(n, math.ceil(float(np.abs(q_end - q).max()) / config.max_joint_step_rad))
            for k in range(1, n + 1):
                s = _smooth(k / n)
                target = np.eye(4)
                target[:3, :3] = _slerp_matrix(pose[:3, :3], wp.pose[:3, :3], s)
                target[:3, 3] = pose[:3, 3] + s * (wp.pose[:3, 3] - pose[:3, 3])
                q, _ = solve_ik(target, q, iterations=20)
                rows.append(np.append(q, wp.gripper_m))
        else:
            q_end = _solve_ik_near(wp.pose, q)
            # Smoothstep timing doubles the peak speed of a linear ramp: budget for it.
            n = max(1, math.ceil(1.5 * float(np.abs(q_end - q).max()) / config.max_joint_step_rad))
            q0 = q
            for k in range(1, n + 1):
                rows.append(np.append(q0 + _smooth(k / n) * (q_end - q0), wp.gripper_m))
            q = q_end
        for _ in range(wp.hold_ticks):
            rows.append(np.append(q, wp.gripper_m))
        pose = wp.pose
        marks.append((wp.label, len(rows)))
    return np.array(rows).reshape(-1, ACTION_DIM), marks


def _tilted(pose: FloatArray, angle_rad: float) -> FloatArray:
    """`pose` with its approach axis tilted outward (away from the base) by `angle_rad` about the TCP."""
    radial = np.array([pose[0, 3], pose[1, 3], 0.0])
    radial /= max(1e-9, float(np.linalg.norm(radial)))
    axis = np.cross([0.0, 0.0, 1.0], radial)
    out = pose.copy()
    for sign in (1.0, -1.0):
        k = sign * axis
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        rot = np.eye(3) + math.sin(angle_rad) * kx + (1 - math.cos(angle_rad)) * kx @ kx
        out[:3, :3] = rot @ pose[:3, :3]
        if out[:3, 2] @ radial >= pose[:3, 2] @ radial:
            return out
    return out


def reachable_pose(pose: FloatArray, seed: FloatArray) -> FloatArray:
    """`pose`, or the least outward-tilted version of it that the IK meets exactly (up to 0.9 rad)."""
    for k in range(10):
        candidate = _tilted(pose, 0.1 * k) if k else pose
        _, _, ok_exact = _exact_ik(candidate, seed)
        if ok_exact:
            return candidate
    return pose


def _exact_ik(target: FloatArray, seed: FloatArray) -> tuple[FloatArray, float, bool]:
    q, pos_err, rot_err = _dls(target, seed, 60, 5e-4, 5e-3, 0.3, 0.02)
    return q, pos_err, bool(pos_err < 1.5e-3 and rot_err < 1.5e-2)


def _solve_ik_near(target: FloatArray, q: FloatArray) -> FloatArray:
    """IK from `q` and from its wrist-flipped twin (joint 5 mirrored), the nearest solution that reaches.

    Pitching the gripper from pointing down to pointing outward takes joint 5 through zero, the wrist
    singularity where a local solver started on one side stalls; the mirrored seed starts on the other side.
    """
    flipped = q.copy()
    flipped[3] = 0.0
    flipped[4] = -q[4]
    best, best_cost = None, math.inf
    for seed in (q, flipped):
        sol, ok = solve_ik(target, seed)
        cost = float(np.abs(sol - q).max()) + (0.0 if ok else 10.0)
        if cost < best_cost:
            best, best_cost = sol, cost
    assert best is not None
    return best


def _smooth(s: float) -> float:
    return s * s * (3.0 - 2.0 * s)


# -- task scripts --------------------------------------------------------------------------------------------


def _yaw_of(pose7: FloatArray) -> float:
    r = matrix_from_quat(pose7[3:7])
    return math.atan2(r[1, 0], r[0, 0])


@dataclass
class _Grasp:
    """Where and how the expert grasps: the TCP pose at the grasp and the opening before closing."""

    pose: FloatArray
    open_m: float


def plan_grasp(spec: SceneSpec, poses: dict[str, FloatArray]) -> _Grasp:
    """The grasp pose for the task's object, from its true pose."""
    obj = spec.pick
    p = np.asarray(poses[obj.name])
    centre = p[:3].copy()
    if obj.shape == "capsule":
        axis_yaw = _yaw_of(p)
        grip = centre.copy()
        if spec.task == "slot_pen":
            # Grasp off-centre, toward the end away from the base, so that after the wrist turns the pen
            # upright its longer part hangs below the fingers (see _slot_pen_place).
            axis = np.array([math.cos(axis_yaw), math.sin(axis_yaw), 0.0])
            if axis[:2] @ centre[:2] < 0:
                axis = -axis
            grip[:2] += (obj.dims["half_length"] - 0.015) * axis[:2]
        grip[2] = centre[2] + 0.002
        width = 2 * obj.dims["radius"]
        return _Grasp(top_down(grip, grasp_yaw(grip, axis_yaw)), min(GRIPPER_MAX_OPENING_M, width + 0.035))
    if obj.shape == "lid":
        # The handle's long side runs along the lid's y axis.
        handle_yaw = _yaw_of(p) + math.pi / 2
        grip = centre.copy()
        grip[2] = centre[2] + obj.dims["thickness"] / 2 + obj.dims["handle_height"] / 2 + 0.006
        return _Grasp(top_down(grip, grasp_yaw(grip, handle_yaw)), obj.dims["handle_width"] + 0.035)
    if obj.shape == "tape":
        # Pinch the roll's wall at its side (tangential to the base direction), one finger in the hole.
        mid = (obj.dims["outer_radius"] + obj.dims["inner_radius"]) / 2
        radial = centre[:2] / np.linalg.norm(centre[:2])
        side = np.array([-radial[1], radial[0]])
        grip = centre.copy()
        grip[:2] += mid * side
        grip[2] = centre[2] + obj.dims["height"] / 2 - 0.009
        wall = obj.dims["outer_radius"] - obj.dims["inner_radius"]
        yaw = math.atan2(side[1], side[0])
        yaw = yaw + math.pi * round((natural_yaw(grip) - yaw) / math.pi)
        return _Grasp(top_down(grip, yaw), min(GRIPPER_MAX_OPENING_M, wall + 0.03))
    raise ValueError(f"the expert cannot grasp a '{obj.shape}'")


def pick_waypoints(grasp: _Grasp, config: ExpertConfig, lift_z: float) -> list[Waypoint]:
    above = grasp.pose.copy()
    above[2, 3] += config.hover_m
    lifted = grasp.pose.copy()
    lifted[2, 3] = max(lift_z, grasp.pose[2, 3] + 0.06)
    return [
        Waypoint(above, grasp.open_m, hold_ticks=1, label="approach"),
        Waypoint(
            grasp.pose,
            grasp.open_m,
            linear=True,
            hold_ticks=2,
            speed_m_per_tick=0.012,
            label="descend",
            exact=True,
        ),
        Waypoint(grasp.pose, 0.0, hold_ticks=config.close_ticks, label="close", exact=True),
        Waypoint(lifted, 0.0, linear=True, hold_ticks=1, speed_m_per_tick=0.015, label="lift"),
    ]


def place_waypoints(
    spec: SceneSpec, poses: dict[str, FloatArray], tcp: FloatArray, config: ExpertConfig
) -> list[Waypoint]:
    """Carry, place, release and retreat, from the object's pose in the hand (`poses`, `tcp` measured now)."""
    obj, goal = spec.pick, spec.goal
    obj_pose = np.asarray(poses[obj.name])
    goal_pose = np.asarray(poses[goal.name])
    in_hand = obj_pose[:3] - tcp[:3, 3]
    yaw_now = math.atan2(tcp[1, 0], tcp[0, 0])
    if spec.task == "slot_pen":
        return _slot_pen_place(spec, obj_pose, goal_pose, tcp, config)
    if spec.task == "place_carrot":
        target_xy = goal_pose[:2]
        release_z = goal_pose[2] + goal.dims["height"] + 0.035
        yaw = natural_yaw(np.append(target_xy, 0.0))
        # Carrots lie across the pot whichever way: keep the grasp's yaw relative to the arm.
        yaw = yaw_now + _wrap(yaw - natural_yaw(tcp[:3, 3]))
        place = top_down(np.array([target_xy[0], target_xy[1], release_z]), yaw)
    elif spec.task == "remove_lid":
        platter_yaw = _yaw_of(goal_pose)
        off = np.asarray(spec.goal_offset_m)
        c, s = math.cos(platter_yaw), math.sin(platter_yaw)
        target_xy = goal_pose[:2] + np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])
        lid_bottom_above_tcp = in_hand[2] - obj.dims["thickness"] / 2
        surface = goal_pose[2] + goal.dims["height"]
        release_z = surface + 0.012 - lid_bottom_above_tcp
        # Keep the world yaw of the lid: the TCP moves so that the lid's centre lands on the target.
        place = top_down(np.array([target_xy[0] - in_hand[0], target_xy[1] - in_hand[1], release_z]), yaw_now)
    elif spec.task == "stack_tape":
        top_of_grey = goal_pose[2] + goal.dims["height"] / 2
        release_z = top_of_grey + obj.dims["height"] / 2 + 0.006 - in_hand[2]
        target = goal_pose[:2] - in_hand[:2]
        place = top_down(np.array([target[0], target[1], release_z]), yaw_now)
    else:
        raise ValueError(f"no placing script for task '{spec.task}'")
    above = place.copy()
    above[2, 3] = max(place[2, 3] + 0.05, config.lift_m)
    retreat = place.copy()
    retreat[2, 3] = above[2, 3] + 0.03
    return [
        Waypoint(above, 0.0, hold_ticks=1, label="carry"),
        Waypoint(place, 0.0, linear=True, hold_ticks=2, speed_m_per_tick=0.012, label="lower", exact=True),
        Waypoint(
            place, GRIPPER_MAX_OPENING_M * 0.7, hold_ticks=config.close_ticks, label="release", exact=True
        ),
        Waypoint(retreat, GRIPPER_MAX_OPENING_M * 0.7, linear=True, hold_ticks=3, label="retreat"),
    ]


def _slot_pen_place(
    spec: SceneSpec, pen_pose: FloatArray, holder_pose: FloatArray, tcp: FloatArray, config: ExpertConfig
) -> list[Waypoint]:
    """Turn the pen upright, carry it over the holder, lower it in, let go.

    The pen lies pointing away from the base, pinched across (closing axis tangential) off-centre toward its
    outer end. Pitching the gripper about its closing axis until it points horizontally outward stands the
    pen up with its longer part below the fingers; the same posture, turned about the vertical, reaches the
    holder.
    """
    pen, holder = spec.pick, spec.goal
    centre_in_tcp = tcp[:3, :3].T @ (pen_pose[:3] - tcp[:3, 3])
    outward = np.append(tcp[:2, 3] / np.linalg.norm(tcp[:2, 3]), 0.0)
    # The upright posture is built from an ideal grasp frame whose closing axis is exactly tangential, so the
    # pitch is joint 5 alone; the arm gets there in joint space (through the wrist singularity at joint 5 = 0,
    # where a Cartesian path would spin joints 4 and 6).
    raised = tcp.copy()
    raised[2, 3] = max(tcp[2, 3], 0.22)
    tangent_yaw = math.atan2(outward[1], outward[0]) + math.pi / 2
    now_yaw = math.atan2(tcp[1, 0], tcp[0, 0])
    rolled = top_down(raised[:3, 3], tangent_yaw + math.pi * round((now_yaw - tangent_yaw) / math.pi))
    options = [rolled[:3, :3] @ _rot_x(sign * math.pi / 2) for sign in (1.0, -1.0)]
    upright = max(options, key=lambda r: float(r[:, 2] @ outward))
    hang = upright @ centre_in_tcp
    if hang[2] > 0.0:
        raise ValueError(
            "sim_expert: the pen was grasped with its longer part toward the base; cannot slot it"
        )
    tip_below_tcp = -hang[2] + pen.dims["half_length"]
    hx = holder_pose[:2]
    turn_about_z = math.atan2(hx[1], hx[0]) - math.atan2(outward[1], outward[0])
    upright_at_holder = rot_z(turn_about_z) @ upright
    hang_at_holder = upright_at_holder @ centre_in_tcp
    rim = holder_pose[2] + holder.dims["height"]
    over = np.eye(4)
    over[:3, :3] = upright_at_holder
    over[:3, 3] = [hx[0] - hang_at_holder[0], hx[1] - hang_at_holder[1], rim + tip_below_tcp + 0.025]
    # Let go with the tip 3 cm inside: the pen drops the rest of the way and leans on the walls. (Lower, the
    # Piper could not keep the gripper horizontal: joint 5 stops at -1.22 rad.)
    inserted = over.copy()
    inserted[2, 3] = rim + tip_below_tcp - 0.03
    turned = rolled.copy()
    turned[:3, :3] = upright
    retreat = inserted.copy()
    retreat[:3, 3] -= 0.05 * upright_at_holder[:, 2]
    retreat[2, 3] += 0.04
    return [
        Waypoint(turned, 0.0, hold_ticks=2, label="turn upright", exact=True),
        Waypoint(over, 0.0, hold_ticks=3, label="carry", exact=True),
        Waypoint(
            inserted, 0.0, linear=True, hold_ticks=2, speed_m_per_tick=0.008, label="insert", exact=True
        ),
        Waypoint(
            inserted, GRIPPER_MAX_OPENING_M * 0.6, hold_ticks=config.close_ticks, label="release", exact=True
        ),
        Waypoint(retreat, GRIPPER_MAX_OPENING_M * 0.6, linear=True, hold_ticks=3, label="retreat"),
    ]


def _rot_x(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


# -- the policy ----------------------------------------------------------------------------------------------


@dataclass
class _Plan:
    actions: FloatArray
    start_tick: int
    marks: list[tuple[str, int]] = field(default_factory=list)
    phase: str = "pick"
    corrected: bool = False

    def end_of(self, label: str) -> int:
        for name, tick in self.marks:
            if name == label:
                return self.start_tick + tick
        raise KeyError(label)


class SimExpert:
    """Scripted expert for the simulated Piper, with the VLA interface (`sample_chunks` -> (K, H, 7)).

    Privileged: it reads the true object poses and the scene spec from `Observation.extras` (published only by
    the simulated driver) and plans approach, descend, grasp, lift, carry, place, release, retreat with its own
    IK on the shared DH table. The plan is indexed by the driver's tick, so a tree that executes only part of a
    chunk before asking again gets a consistent continuation. After the grasp it re-plans the transport from
    the object's pose in the hand (or retries the grasp if the object was missed), and it re-plans from the
    measured joints whenever someone else moved the arm.

    Args:
        config: the expert's parameters.
    """

    def __init__(self, config: ExpertConfig | None = None) -> None:
        self.config = config or ExpertConfig()
        self.chunk_length = self.config.chunk_length
        self._plan: _Plan | None = None
        self._attempts = 0
        self._last_tick = -1

    def reset(self) -> None:
        self._plan = None
        self._attempts = 0
        self._last_tick = -1

    @property
    def finished(self) -> bool:
        """The plan has been played to its end (the object placed and the gripper withdrawn, or given up)."""
        plan = self._plan
        if plan is None or plan.phase == "pick":
            return False
        return self._last_tick >= plan.start_tick + len(plan.actions) - 1

    def sample_chunks(
        self, observation: Observation, num_samples: int, noise_std: float, rng: np.random.Generator
    ) -> FloatArray:
        """K identical chunks of the expert's plan from this observation's tick (it ignores the noise)."""
        del noise_std, rng
        extras = observation.extras
        if "object_poses" not in extras or "scene" not in extras or "tick" not in extras:
            raise ValueError(
                "sim_expert needs the simulated Piper's privileged extras (object_poses, scene, tick); it cannot "
                "drive a real arm or another simulator"
            )
        tick = int(extras["tick"])
        self._last_tick = tick
        spec: SceneSpec = extras["scene"]
        poses = {k: np.asarray(v) for k, v in extras["object_poses"].items()}
        q = np.asarray(observation.joint_positions_rad, float)
        self._update_plan(spec, poses, q, observation.gripper_opening_m, tick)
        assert self._plan is not None
        plan = self._plan
        idx = np.clip(np.arange(tick, tick + self.chunk_length) - plan.start_tick, 0, len(plan.actions) - 1)
        chunk = plan.actions[idx]
        return np.repeat(chunk[None], max(1, int(num_samples)), axis=0)

    @property
    def phase(self) -> str:
        return "none" if self._plan is None else self._plan.phase

    def _update_plan(
        self, spec: SceneSpec, poses: dict[str, FloatArray], q: FloatArray, gripper_m: float, tick: int
    ) -> None:
        plan = self._plan
        if plan is None:
            self._plan = self._pick_plan(spec, poses, q, tick)
            return
        i = min(max(tick - plan.start_tick, 0), len(plan.actions) - 1)
        # The servos lag the plan by a tick or two (the wrist's soft gains more): compare with the recent plan.
        recent = plan.actions[max(0, i - 3) : i + 1, :6]
        deviated = float(np.abs(recent - q).max(axis=1).min()) > self.config.replan_deviation_rad
        if plan.phase == "pick" and tick >= plan.end_of("close"):
            if self._holding(spec, poses, q, gripper_m):
                self._plan = self._place_plan(spec, poses, q, tick)
            elif self._attempts < 3:
                self._plan = self._pick_plan(spec, poses, q, tick)
            else:
                self._plan = _Plan(np.append(q, GRIPPER_MAX_OPENING_M)[None], tick, phase="give up")
        elif (
            plan.phase == "place"
            and not plan.corrected
            and spec.task != "slot_pen"
            and tick >= plan.end_of("carry")
            and self._holding(spec, poses, q, gripper_m)
        ):
            # Above the goal: measure the object in the hand again and correct the placing (it may have
            # slipped a little while the arm swung over).
            self._plan = self._place_plan(spec, poses, q, tick)
            self._plan.corrected = True
        elif deviated and plan.phase == "pick":
            self._plan = self._pick_plan(spec, poses, q, tick)
        elif deviated and plan.phase == "place":
            if self._holding(spec, poses, q, gripper_m):
                self._plan = self._place_plan(spec, poses, q, tick)
            else:
                self._plan = self._pick_plan(spec, poses, q, tick)

    def _holding(
        self, spec: SceneSpec, poses: dict[str, FloatArray], q: FloatArray, gripper_m: float
    ) -> bool:
        tcp = tcp_pose(q)
        obj = poses[spec.pick.name]
        near = float(np.linalg.norm(obj[:3] - tcp[:3, 3])) < 0.09
        return near and gripper_m > 0.002

    def _pick_plan(self, spec: SceneSpec, poses: dict[str, FloatArray], q: FloatArray, tick: int) -> _Plan:
        self._attempts += 1
        grasp = plan_grasp(spec, poses)
        start = tcp_pose(q)
        waypoints = []
        if start[2, 3] < grasp.pose[2, 3] + self.config.hover_m - 0.01:
            # Leave upward first (after a missed grasp the fingers are down among the objects).
            up = start.copy()
            up[2, 3] = grasp.pose[2, 3] + self.config.hover_m
            waypoints.append(Waypoint(up, grasp.open_m, linear=True, label="up"))
        waypoints += pick_waypoints(grasp, self.config, self.config.lift_m)
        actions, marks = interpolate(q, start, waypoints, self.config)
        return _Plan(actions, tick, marks, phase="pick")

    def _place_plan(self, spec: SceneSpec, poses: dict[str, FloatArray], q: FloatArray, tick: int) -> _Plan:
        plan = self._plan
        assert plan is not None
        # Finish the lift that is already under way, then carry: re-planning starts where the lift ends.
        lift_end = plan.end_of("lift") if plan.phase == "pick" else -1
        if tick < lift_end:
            head = plan.actions[tick - plan.start_tick : lift_end - plan.start_tick]
            q_from = head[-1, :6]
        else:
            head = np.empty((0, ACTION_DIM))
            q_from = q
        measured_tcp = tcp_pose(q)
        planned_tcp = tcp_pose(q_from)
        # The object moves with the hand: shift its pose by the hand's remaining motion.
        obj_name = spec.pick.name
        shifted = dict(poses)
        moved = poses[obj_name].copy()
        moved[:3] = poses[obj_name][:3] + (planned_tcp[:3, 3] - measured_tcp[:3, 3])
        shifted[obj_name] = moved
        tail, marks = interpolate(
            q_from, planned_tcp, place_waypoints(spec, shifted, planned_tcp, self.config), self.config
        )
        actions = np.vstack([head, tail]) if len(head) else tail
        marks = [(name, t + len(head)) for name, t in marks]
        return _Plan(actions, tick, marks, phase="place")
