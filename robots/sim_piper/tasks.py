"""The paper's four tabletop tasks and five test conditions: scene specs, MJCF objects and success predicates."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from afi_bt.robots.sim_piper.model import (
    WORLD_CONAFFINITY,
    WORLD_CONTYPE,
    fmt,
    matrix_from_quat,
    quat_from_matrix,
    rot_z,
)
from afi_bt.types import EpisodeOutcome, FloatArray

TASKS = ("place_carrot", "remove_lid", "slot_pen", "stack_tape")
CONDITIONS = ("id", "position", "color", "task", "background")

INSTRUCTIONS = {
    "place_carrot": "Pick up the carrot and place it in the pot.",
    "remove_lid": "Remove the lid from the pot.",
    "slot_pen": "Slot the yellow pen into the holder.",
    "stack_tape": "Stack the brown tape on top of the grey tape.",
}

WHITE_TABLE = (0.92, 0.92, 0.9, 1.0)
BLACK_TABLE = (0.06, 0.06, 0.06, 1.0)

#: Episode length per task at 10 Hz (the expert needs about half of it).
MAX_TICKS = {"place_carrot": 160, "remove_lid": 180, "slot_pen": 220, "stack_tape": 180}


@dataclass(frozen=True)
class ObjectSpec:
    """One object of a scene.

    Attributes:
        name: the label the instruction uses ("carrot", "brown tape"); segmentation reports it.
        shape: one of "capsule", "plate", "pot", "lid", "platter", "cup", "holder", "tape".
        dims: the shape's sizes in m (keys per shape, see `object_mjcf`).
        position_m: the body origin in the base frame (capsule, lid, cup, tape: the centre; static
            containers and plates: the bottom centre, on the table).
        yaw_rad: rotation about the vertical.
        rgba: colour.
        free: movable (a free joint) or fixed to the table.
        density_kg_m3: material density of movable objects.
    """

    name: str
    shape: str
    dims: Mapping[str, float]
    position_m: tuple[float, float, float]
    yaw_rad: float = 0.0
    rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)
    free: bool = True
    density_kg_m3: float = 800.0

    @property
    def body(self) -> str:
        """The MJCF body name (the label with spaces turned into underscores)."""
        return "obj_" + self.name.replace(" ", "_")


@dataclass(frozen=True)
class SceneSpec:
    """Everything that fixes one episode's scene, reproducible from (task, condition, seed).

    Attributes:
        task: task name (`TASKS`).
        condition: test condition (`CONDITIONS`).
        seed: the episode seed (it jitters positions by about +-1 cm, as real resets do).
        instruction: the instruction given to the policy.
        objects: the scene's objects.
        table_rgba: table top colour.
        roles: what each object is for the task: "pick" (the object to move), "goal" (where it goes), and for
            some tasks "avoid" (a distractor).
        goal_offset_m: for remove_lid: where on the platter (offset from its centre) the lid should go.
        max_ticks: episode length at the default control rate.
    """

    task: str
    condition: str
    seed: int
    instruction: str
    objects: tuple[ObjectSpec, ...]
    table_rgba: tuple[float, float, float, float]
    roles: Mapping[str, str]
    goal_offset_m: tuple[float, float] = (0.0, 0.0)
    max_ticks: int = 200

    def object(self, name: str) -> ObjectSpec:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(
            f"no object '{name}' in the {self.task} scene; objects: {[o.name for o in self.objects]}"
        )

    @property
    def pick(self) -> ObjectSpec:
        return self.object(self.roles["pick"])

    @property
    def goal(self) -> ObjectSpec:
        return self.object(self.roles["goal"])


# -- scene specs ---------------------------------------------------------------------------------------------

_CARROT = {"radius": 0.012, "half_length": 0.038}
_SAUSAGE = {"radius": 0.0135, "half_length": 0.036}
_POT = {"inner_radius": 0.065, "wall": 0.008, "height": 0.075, "bottom": 0.006}
_PLATE = {"radius": 0.075, "height": 0.012}
_LID = {
    "radius": 0.077,
    "thickness": 0.006,
    "handle_length": 0.05,
    "handle_width": 0.014,
    "handle_height": 0.022,
}
_PLATTER = {"half_x": 0.105, "half_y": 0.18, "height": 0.01}
_CUP = {"radius": 0.033, "height": 0.09}
_HOLDER = {"inner_half": 0.022, "wall": 0.006, "height": 0.095, "bottom": 0.006}
_PEN = {"radius": 0.0065, "half_length": 0.07}
_THIN_PEN = {"radius": 0.0045, "half_length": 0.072}
_TAPE = {"outer_radius": 0.045, "inner_radius": 0.028, "height": 0.028, "segments": 12}
_WIDE_TAPE = {"outer_radius": 0.04, "inner_radius": 0.024, "height": 0.045, "segments": 8}

ORANGE = (0.95, 0.45, 0.08, 1.0)
GREEN = (0.25, 0.65, 0.3, 1.0)
BLUE = (0.2, 0.4, 0.85, 1.0)
STEEL = (0.78, 0.8, 0.83, 1.0)
GREY_LID = (0.42, 0.42, 0.44, 1.0)
YELLOW = (0.98, 0.85, 0.1, 1.0)
PINK = (0.98, 0.45, 0.7, 1.0)
RED = (0.85, 0.1, 0.1, 1.0)
BROWN = (0.55, 0.35, 0.17, 1.0)
GREY_TAPE = (0.55, 0.56, 0.58, 1.0)
KRAFT = (0.72, 0.56, 0.36, 1.0)


def _jitter(rng: np.random.Generator, jitter_m: float) -> FloatArray:
    return rng.uniform(-jitter_m, jitter_m, size=2)


def _at(xy: FloatArray, z: float) -> tuple[float, float, float]:
    return (float(xy[0]), float(xy[1]), float(z))


def _place_carrot(
    condition: str, rng: np.random.Generator, jitter_m: float, yaw_jitter: float, shift: FloatArray
) -> dict:
    plate_xy = np.array([0.27, 0.12])
    pot_xy = np.array([0.29, -0.13])
    plate_xy = plate_xy + shift
    plate_xy = plate_xy + _jitter(rng, jitter_m)
    pot_xy = pot_xy + _jitter(rng, jitter_m)
    item_xy = plate_xy + _jitter(rng, jitter_m * 0.5)
    name, dims, rgba = (
        ("sausage", _SAUSAGE, (0.62, 0.24, 0.14, 1.0)) if condition == "task" else ("carrot", _CARROT, ORANGE)
    )
    plate_rgba = BLUE if condition == "color" else GREEN
    objects = (
        ObjectSpec("plate", "plate", _PLATE, _at(plate_xy, 0.0), rgba=plate_rgba, free=False),
        ObjectSpec(
            name,
            "capsule",
            dims,
            _at(item_xy, _PLATE["height"] + dims["radius"] + 0.001),
            yaw_rad=float(rng.uniform(-yaw_jitter, yaw_jitter)),
            rgba=rgba,
            density_kg_m3=700.0,
        ),
        ObjectSpec("pot", "pot", _POT, _at(pot_xy, 0.0), rgba=(0.25, 0.25, 0.28, 1.0), free=False),
    )
    instruction = (
        "Pick up the sausage and place it in the pot."
        if condition == "task"
        else INSTRUCTIONS["place_carrot"]
    )
    return {"objects": objects, "roles": {"pick": name, "goal": "pot"}, "instruction": instruction}


def _remove_lid(
    condition: str, rng: np.random.Generator, jitter_m: float, yaw_jitter: float, shift: FloatArray
) -> dict:
    pot_xy = np.array([0.27, -0.13])
    platter_xy = np.array([0.30, 0.17])
    pot_xy = pot_xy + shift + _jitter(rng, jitter_m)
    platter_xy = platter_xy + _jitter(rng, jitter_m)
    lid_xy = pot_xy + _jitter(rng, 0.002)
    lid_z = _POT["height"] + _LID["thickness"] / 2 + 0.001
    # The demonstrations place the lid in both halves (regions A, B) of the platter; the seed picks one.
    region = 1.0 if rng.uniform() < 0.5 else -1.0
    objects = [
        ObjectSpec("pot", "pot", _POT, _at(pot_xy, 0.0), rgba=(0.25, 0.25, 0.28, 1.0), free=False),
        ObjectSpec(
            "lid",
            "lid",
            _LID,
            _at(lid_xy, lid_z),
            yaw_rad=float(rng.uniform(-yaw_jitter, yaw_jitter)),
            rgba=GREY_LID if condition == "color" else STEEL,
            density_kg_m3=1600.0,
        ),
        ObjectSpec(
            "platter", "platter", _PLATTER, _at(platter_xy, 0.0), rgba=(0.86, 0.78, 0.6, 1.0), free=False
        ),
    ]
    instruction = INSTRUCTIONS["remove_lid"]
    roles = {"pick": "lid", "goal": "platter"}
    if condition == "task":
        cup_xy = platter_xy + np.array([0.0, -region * _PLATTER["half_y"] / 2]) + _jitter(rng, jitter_m * 0.5)
        objects.append(
            ObjectSpec(
                "black cup",
                "cup",
                _CUP,
                _at(cup_xy, _PLATTER["height"] + _CUP["height"] / 2 + 0.001),
                rgba=(0.05, 0.05, 0.05, 1.0),
                density_kg_m3=400.0,
            )
        )
        instruction += " Avoid the black cup."
        roles["avoid"] = "black cup"
    return {
        "objects": tuple(objects),
        "roles": roles,
        "instruction": instruction,
        "goal_offset_m": (0.0, float(region * _PLATTER["half_y"] / 2)),
    }


def _slot_pen(
    condition: str, rng: np.random.Generator, jitter_m: float, yaw_jitter: float, shift: FloatArray
) -> dict:
    plate_xy = np.array([0.27, 0.13])
    # The holder stands a little further out than the other tasks' goals: the arm turns the pen upright with
    # its gripper horizontal, which needs the wrist about 0.2 m from the base axis.
    holder_xy = np.array([0.35, -0.12])
    plate_xy = plate_xy + shift + _jitter(rng, jitter_m)
    holder_xy = holder_xy + _jitter(rng, jitter_m)
    pen_xy = plate_xy + _jitter(rng, jitter_m * 0.5)
    # The pen lies pointing away from the robot, the way a person puts it down in front of the arm.
    pen_yaw = math.atan2(pen_xy[1], pen_xy[0]) + float(rng.uniform(-yaw_jitter, yaw_jitter))
    dims = _THIN_PEN if condition == "task" else _PEN
    rgba = {"color": PINK, "task": RED}.get(condition, YELLOW)
    objects = (
        ObjectSpec("plate", "plate", _PLATE, _at(plate_xy, 0.0), rgba=BLUE, free=False),
        ObjectSpec(
            "pen",
            "capsule",
            dims,
            _at(pen_xy, _PLATE["height"] + dims["radius"] + 0.001),
            yaw_rad=pen_yaw,
            rgba=rgba,
            density_kg_m3=900.0,
        ),
        ObjectSpec(
            "holder",
            "holder",
            _HOLDER,
            _at(holder_xy, 0.0),
            yaw_rad=float(rng.uniform(-0.2, 0.2)),
            rgba=(0.3, 0.3, 0.35, 1.0),
            free=False,
        ),
    )
    return {
        "objects": objects,
        "roles": {"pick": "pen", "goal": "holder"},
        "instruction": INSTRUCTIONS["slot_pen"],
    }


def _stack_tape(
    condition: str, rng: np.random.Generator, jitter_m: float, yaw_jitter: float, shift: FloatArray
) -> dict:
    brown_xy = np.array([0.28, 0.12])
    grey_xy = np.array([0.30, -0.08])
    brown_xy, grey_xy = brown_xy + shift, grey_xy + shift  # the whole tape area moves
    brown_xy = brown_xy + _jitter(rng, jitter_m)
    grey_xy = grey_xy + _jitter(rng, jitter_m)
    brown_dims = _WIDE_TAPE if condition == "task" else _TAPE
    brown_rgba = {"color": GREY_TAPE, "task": KRAFT}.get(condition, BROWN)
    objects = (
        ObjectSpec(
            "brown tape",
            "tape",
            brown_dims,
            _at(brown_xy, brown_dims["height"] / 2 + 0.001),
            yaw_rad=float(rng.uniform(-yaw_jitter, yaw_jitter)),
            rgba=brown_rgba,
            density_kg_m3=550.0,
        ),
        ObjectSpec(
            "grey tape",
            "tape",
            _TAPE,
            _at(grey_xy, _TAPE["height"] / 2 + 0.001),
            yaw_rad=float(rng.uniform(-yaw_jitter, yaw_jitter)),
            rgba=GREY_TAPE,
            density_kg_m3=550.0,
        ),
    )
    return {
        "objects": objects,
        "roles": {"pick": "brown tape", "goal": "grey tape"},
        "instruction": INSTRUCTIONS["stack_tape"],
    }


#: How far the position condition moves each task's pick area (the paper's shifts: 15 cm for the carrot and its
#: plate, 5 cm for the pot with its lid, the pen's plate and the whole tape area).
POSITION_SHIFT_M = {
    "place_carrot": (0.06, 0.137),
    "remove_lid": (0.04, -0.03),
    "slot_pen": (0.035, 0.035),
    "stack_tape": (0.03, -0.04),
}

_BUILDERS: dict[str, Callable[[str, np.random.Generator, float, float, FloatArray], dict]] = {
    "place_carrot": _place_carrot,
    "remove_lid": _remove_lid,
    "slot_pen": _slot_pen,
    "stack_tape": _stack_tape,
}


def build_scene_spec(
    task: str,
    condition: str = "id",
    seed: int = 0,
    jitter_m: float = 0.01,
    yaw_jitter_rad: float = 0.15,
    layout_shift_m: tuple[float, float] = (0.0, 0.0),
) -> SceneSpec:
    """The scene of one episode: reproducible from (task, condition, seed).

    Args:
        task: one of `TASKS`.
        condition: one of `CONDITIONS` ("id", "position", "color", "task", "background").
        seed: the episode seed; it jitters object positions by up to `jitter_m` and yaws by `yaw_jitter_rad`.
        jitter_m: reset jitter of positions (the paper's human resets; 0 gives the nominal scene).
        yaw_jitter_rad: reset jitter of object yaws.
        layout_shift_m: a further (x, y) move of the objects the position condition moves (`POSITION_SHIFT_M`),
            on top of the condition's own; recordings use it to vary where the task is laid out.

    Raises:
        ValueError: an unknown task or condition (the message lists the valid ones).
    """
    if task not in _BUILDERS:
        raise ValueError(f"unknown task '{task}'; valid tasks: {', '.join(TASKS)}")
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition '{condition}'; valid conditions: {', '.join(CONDITIONS)}")
    # One stream per (task, condition, seed), independent of the order episodes are built in.
    rng = np.random.default_rng([TASKS.index(task), CONDITIONS.index(condition), int(seed)])
    shift = np.asarray(layout_shift_m, dtype=float).reshape(2)
    if condition == "position":
        shift = shift + np.asarray(POSITION_SHIFT_M[task])
    parts = _BUILDERS[task](condition, rng, jitter_m, yaw_jitter_rad, shift)
    return SceneSpec(
        task=task,
        condition=condition,
        seed=int(seed),
        instruction=parts["instruction"],
        objects=parts["objects"],
        table_rgba=BLACK_TABLE if condition == "background" else WHITE_TABLE,
        roles=parts["roles"],
        goal_offset_m=parts.get("goal_offset_m", (0.0, 0.0)),
        max_ticks=MAX_TICKS[task],
    )


def geometry_key(spec: SceneSpec) -> tuple:
    """What the compiled model depends on (shapes, sizes, colours), not where the objects stand."""
    return (
        tuple(
            (o.name, o.shape, tuple(sorted(o.dims.items())), o.rgba, o.free, o.density_kg_m3)
            for o in spec.objects
        ),
        spec.table_rgba,
    )


# -- MJCF ---------------------------------------------------------------------------------------------------


def _ring_boxes(outer: float, inner: float, half_height: float, segments: int, z: float = 0.0) -> list[tuple]:
    """Box segments (pos, yaw, half sizes) approximating a ring (pot walls, tape rolls)."""
    mid = (outer + inner) / 2
    half_thick = (outer - inner) / 2
    # Each box's tangential half-length covers the arc at the outer edge, so the walls have no gaps.
    half_len = outer * math.tan(math.pi / segments) + 1e-4
    boxes = []
    for k in range(segments):
        a = 2 * math.pi * k / segments
        boxes.append(((mid * math.cos(a), mid * math.sin(a), z), a, (half_thick, half_len, half_height)))
    return boxes


def _geom(
    name: str, kind: str, size: tuple, pos: tuple = (0.0, 0.0, 0.0), yaw: float = 0.0, extra: str = ""
) -> str:
    quat = "" if yaw == 0.0 else f' quat="{fmt(quat_from_matrix(rot_z(yaw)))}"'
    return f'<geom name="{name}" type="{kind}" size="{fmt(size)}" pos="{fmt(pos)}"{quat} {extra}/>'


def object_mjcf(obj: ObjectSpec) -> str:
    """The MJCF body of one object (geoms named `<body>_<k>` so segmentation can map them back)."""
    d = obj.dims
    b = obj.body
    col = f'rgba="{fmt(obj.rgba)}" contype="{WORLD_CONTYPE}" conaffinity="{WORLD_CONAFFINITY}"'
    if obj.free:
        col += f' density="{obj.density_kg_m3}"'
    geoms: list[str] = []
    if obj.shape == "capsule":
        # Long axis along the body x; condim 6: torsional friction, so that a pinched capsule does not spin about
        # the pinch axis, and rolling friction, so that a knocked carrot or pen stops within centimetres as a real
        # one does instead of rolling on off the table (a frictionless-rolling capsule kept its speed for metres).
        hl = d["half_length"]
        geoms.append(
            f'<geom name="{b}_0" type="capsule" fromto="{fmt([-hl, 0, 0, hl, 0, 0])}" '
            f'size="{d["radius"]}" condim="6" friction="1 0.01 0.001" {col}/>'
        )
        if obj.name == "carrot":
            geoms.append(
                f'<geom name="{b}_leaf" type="capsule" fromto="{fmt([-hl - 0.004, 0, 0, -hl - 0.022, 0, 0.004])}" '
                f'size="0.004" rgba="0.2 0.6 0.15 1" contype="0" conaffinity="0" density="0"/>'
            )
    elif obj.shape == "plate":
        h = d["height"] / 2
        geoms.append(_geom(f"{b}_0", "cylinder", (d["radius"], h), (0, 0, h), extra=col))
    elif obj.shape == "platter":
        h = d["height"] / 2
        geoms.append(_geom(f"{b}_0", "box", (d["half_x"], d["half_y"], h), (0, 0, h), extra=col))
    elif obj.shape == "pot":
        outer = d["inner_radius"] + d["wall"]
        geoms.append(
            _geom(f"{b}_0", "cylinder", (outer, d["bottom"] / 2), (0, 0, d["bottom"] / 2), extra=col)
        )
        for k, (pos, yaw, size) in enumerate(
            _ring_boxes(outer, d["inner_radius"], d["height"] / 2, 16, d["height"] / 2)
        ):
            geoms.append(_geom(f"{b}_w{k}", "box", size, pos, yaw, extra=col))
        for k, sign in enumerate((1.0, -1.0)):
            geoms.append(
                _geom(
                    f"{b}_h{k}",
                    "box",
                    (0.02, 0.012, 0.005),
                    (sign * (outer + 0.012), 0, d["height"] - 0.012),
                    extra=col,
                )
            )
    elif obj.shape == "lid":
        t = d["thickness"] / 2
        hh = d["handle_height"] / 2
        geoms.append(_geom(f"{b}_0", "cylinder", (d["radius"], t), extra=col))
        # The handle's long side runs along the lid's y, so a pinch across its width (x) grips it.
        geoms.append(
            _geom(
                f"{b}_handle",
                "box",
                (d["handle_width"] / 2, d["handle_length"] / 2, hh),
                (0, 0, t + hh),
                extra=col + ' friction="1.2 0.01 0.0001"',
            )
        )
    elif obj.shape == "cup":
        geoms.append(_geom(f"{b}_0", "cylinder", (d["radius"], d["height"] / 2), extra=col))
    elif obj.shape == "holder":
        w, ih, hgt = d["wall"], d["inner_half"], d["height"]
        geoms.append(
            _geom(f"{b}_0", "box", (ih + w, ih + w, d["bottom"] / 2), (0, 0, d["bottom"] / 2), extra=col)
        )
        for k, (dx, dy) in enumerate(((1, 0), (-1, 0), (0, 1), (0, -1))):
            size = (w / 2, ih + w, hgt / 2) if dx else (ih, w / 2, hgt / 2)
            geoms.append(
                _geom(f"{b}_w{k}", "box", size, (dx * (ih + w / 2), dy * (ih + w / 2), hgt / 2), extra=col)
            )
    elif obj.shape == "tape":
        segs = int(d["segments"])
        for k, (pos, yaw, size) in enumerate(
            _ring_boxes(d["outer_radius"], d["inner_radius"], d["height"] / 2, segs)
        ):
            geoms.append(_geom(f"{b}_{k}", "box", size, pos, yaw, extra=col + ' friction="1 0.01 0.0001"'))
    else:
        raise ValueError(f"unknown shape '{obj.shape}' for object '{obj.name}'")
    quat = fmt(quat_from_matrix(rot_z(obj.yaw_rad)))
    joint = f'<freejoint name="{b}_joint"/>' if obj.free else ""
    inner = "\n    ".join(geoms)
    return f'<body name="{b}" pos="{fmt(obj.position_m)}" quat="{quat}">\n    {joint}\n    {inner}\n  </body>'


def scene_objects_mjcf(spec: SceneSpec) -> str:
    return "\n  ".join(object_mjcf(o) for o in spec.objects)


# -- success predicates --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SceneState:
    """What the success predicates read from the simulator (all in the base frame).

    Attributes:
        poses: object name -> (7,) position (m) and quaternion (w, x, y, z).
        speeds_m_s: object name -> linear speed.
        touching_gripper: names of the objects the finger pads touch.
    """

    poses: Mapping[str, FloatArray]
    speeds_m_s: Mapping[str, float] = field(default_factory=dict)
    touching_gripper: frozenset[str] = frozenset()


def _rotation(pose: FloatArray) -> FloatArray:
    return matrix_from_quat(np.asarray(pose)[3:7])


def _tilt_rad(pose: FloatArray) -> float:
    """Angle between the object's z axis and the vertical."""
    return float(math.acos(max(-1.0, min(1.0, _rotation(pose)[2, 2]))))


def _local_xy(pose: FloatArray, point: FloatArray) -> FloatArray:
    """`point`'s horizontal offset in the yaw frame of `pose` (for boxes and holders)."""
    r = _rotation(pose)
    yaw = math.atan2(r[1, 0], r[0, 0])
    delta = np.asarray(point)[:2] - np.asarray(pose)[:2]
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * delta[0] + s * delta[1], -s * delta[0] + c * delta[1]])


def _place_carrot_success(spec: SceneSpec, state: SceneState) -> EpisodeOutcome:
    item, pot = spec.pick, spec.goal
    p, q = np.asarray(state.poses[item.name])[:3], np.asarray(state.poses[pot.name])[:3]
    dist = float(np.hypot(*(p[:2] - q[:2])))
    inner = pot.dims["inner_radius"]
    rim_z = q[2] + pot.dims["height"]
    if item.name in state.touching_gripper:
        return EpisodeOutcome(False, f"{item.name} still in the gripper ({dist:.3f} m from the pot's centre)")
    if dist > inner - 0.5 * item.dims["radius"] or p[2] > rim_z or p[2] < q[2]:
        return EpisodeOutcome(
            False,
            f"{item.name} not in the pot: {dist:.3f} m from its centre, {p[2]:.3f} m high "
            f"(rim {rim_z:.3f} m, inner radius {inner:.3f} m)",
        )
    return EpisodeOutcome(
        True, f"{item.name} in the pot, {dist:.3f} m from its centre, {rim_z - p[2]:.3f} m below the rim"
    )


def _remove_lid_success(spec: SceneSpec, state: SceneState) -> EpisodeOutcome:
    lid, platter = spec.pick, spec.goal
    lid_pose, platter_pose = np.asarray(state.poses[lid.name]), np.asarray(state.poses[platter.name])
    local = _local_xy(platter_pose, lid_pose[:3])
    r = lid.dims["radius"]
    # "Completely within the platter boundaries", with 1 cm of slack for the rim of a real platter.
    margin_x = platter.dims["half_x"] - r + 0.01 - abs(local[0])
    margin_y = platter.dims["half_y"] - r + 0.01 - abs(local[1])
    resting_z = platter_pose[2] + platter.dims["height"] + lid.dims["thickness"] / 2
    dz = float(lid_pose[2] - resting_z)
    if lid.name in state.touching_gripper:
        return EpisodeOutcome(False, "lid still in the gripper")
    if min(margin_x, margin_y) < 0.0:
        return EpisodeOutcome(False, f"lid {-min(margin_x, margin_y):.3f} m over the platter's edge")
    if abs(dz) > 0.015 or _tilt_rad(lid_pose) > 0.2:
        return EpisodeOutcome(
            False,
            f"lid over the platter but not lying on it ({dz:+.3f} m, tilt {_tilt_rad(lid_pose):.2f} rad)",
        )
    avoid = spec.roles.get("avoid")
    if avoid is not None:
        cup = spec.object(avoid)
        cup_pose = np.asarray(state.poses[avoid])
        moved = float(np.hypot(*(cup_pose[:2] - np.asarray(cup.position_m[:2]))))
        if _tilt_rad(cup_pose) > 0.3 or moved > 0.03:
            return EpisodeOutcome(
                False,
                f"lid on the platter but the {avoid} was knocked ({moved:.3f} m, tilt "
                f"{_tilt_rad(cup_pose):.2f} rad)",
            )
    return EpisodeOutcome(True, f"lid on the platter, {min(margin_x, margin_y):.3f} m inside its edge")


def _slot_pen_success(spec: SceneSpec, state: SceneState) -> EpisodeOutcome:
    pen, holder = spec.pick, spec.goal
    pen_pose, holder_pose = np.asarray(state.poses[pen.name]), np.asarray(state.poses[holder.name])
    axis = _rotation(pen_pose)[:, 0]
    ends = pen_pose[:3] + np.outer([1.0, -1.0], axis * pen.dims["half_length"])
    low = ends[int(np.argmin(ends[:, 2]))]
    local_low = _local_xy(holder_pose, low)
    local_mid = _local_xy(holder_pose, pen_pose[:3])
    inner = holder.dims["inner_half"]
    tilt = math.acos(min(1.0, abs(float(axis[2]))))
    depth = float(holder_pose[2] + holder.dims["height"] - low[2])
    if pen.name in state.touching_gripper:
        return EpisodeOutcome(False, "pen still in the gripper")
    inside = bool(np.all(np.abs(local_low) < inner)) and bool(np.all(np.abs(local_mid) < inner + 0.02))
    # "Fully inserted": the lower end within 3 cm of the holder's floor.
    if not inside or depth < holder.dims["height"] - holder.dims["bottom"] - 0.03 or tilt > math.radians(35):
        return EpisodeOutcome(
            False,
            f"pen not in the holder: tip {depth:.3f} m below its rim, tilt {math.degrees(tilt):.0f} deg, "
            f"tip offset {np.abs(local_low).max():.3f} m (opening {inner:.3f} m)",
        )
    return EpisodeOutcome(
        True, f"pen in the holder, tip {depth:.3f} m below the rim, tilt {math.degrees(tilt):.0f} deg"
    )


def _stack_tape_success(spec: SceneSpec, state: SceneState) -> EpisodeOutcome:
    top, bottom = spec.pick, spec.goal
    tp, bp = np.asarray(state.poses[top.name]), np.asarray(state.poses[bottom.name])
    offset = float(np.hypot(*(tp[:2] - bp[:2])))
    gap = float((tp[2] - top.dims["height"] / 2) - (bp[2] + bottom.dims["height"] / 2))
    speed = float(state.speeds_m_s.get(top.name, 0.0))
    if top.name in state.touching_gripper:
        return EpisodeOutcome(False, "brown tape still in the gripper")
    if offset > 0.6 * bottom.dims["outer_radius"] or abs(gap) > 0.01 or _tilt_rad(tp) > 0.25:
        return EpisodeOutcome(
            False,
            f"brown tape not on the grey tape: {offset:.3f} m off centre, gap {gap:+.3f} m, "
            f"tilt {_tilt_rad(tp):.2f} rad",
        )
    if abs(bp[2] - bottom.dims["height"] / 2) > 0.01 or _tilt_rad(bp) > 0.25:
        return EpisodeOutcome(False, "the grey tape is no longer standing on the table")
    if speed > 0.03:
        return EpisodeOutcome(False, f"brown tape on the grey tape but still moving ({speed:.3f} m/s)")
    return EpisodeOutcome(True, f"brown tape resting on the grey tape, {offset:.3f} m off centre")


SUCCESS_PREDICATES: dict[str, Callable[[SceneSpec, SceneState], EpisodeOutcome]] = {
    "place_carrot": _place_carrot_success,
    "remove_lid": _remove_lid_success,
    "slot_pen": _slot_pen_success,
    "stack_tape": _stack_tape_success,
}


def judge(spec: SceneSpec, state: SceneState) -> EpisodeOutcome:
    """The task's success predicate on one simulator state (the driver adds a settling check)."""
    return SUCCESS_PREDICATES[spec.task](spec, state)


def with_positions(spec: SceneSpec, positions: Mapping[str, tuple[float, float, float]]) -> SceneSpec:
    """A copy of `spec` with some objects moved (tests and tools)."""
    objects = tuple(
        replace(
            o,
            position_m=(
                float(positions[o.name][0]),
                float(positions[o.name][1]),
                float(positions[o.name][2]),
            ),
        )
        if o.name in positions
        else o
        for o in spec.objects
    )
    return replace(spec, objects=objects)
