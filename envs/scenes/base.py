"""Manipulation scene: the robot plus a task's objects, its I.D./O.O.D. sampler and success test.

A `Scene` is stateless: `sample(seed, split)` draws a variant (object set, placements, colours,
receptacles, lighting, background), `build(variant)` compiles robot + objects into a C MuJoCo
model (scenes run on the CPU for demonstrations and skill evaluation, not in MJX), `reset` puts
the robot in its standing pose and the objects where the variant says, and `success` reads the
task outcome from sim state. `scene_graph(variant)` exports a small JSON-able description
(objects, receptacles, relations) for the planner.

Only primitive geoms are used, and no collision pair is box-cylinder or box-ellipsoid (MJX
cannot collide those; keeping the rule lets a scene move to MJX later): movable objects are
boxes, spheres and capsules; cylinders appear only as visual geoms.

O.O.D. follows the paper's protocol: unseen object instances and colours, wider and shifted
placements, other receptacles, other lighting and another background than I.D.
"""

from __future__ import annotations

import abc
import dataclasses
import zlib
from typing import Any, ClassVar, Literal

import mujoco
import numpy as np

from envs import robot

Split = Literal["id", "ood"]
SPLITS: tuple[str, ...] = ("id", "ood")
Shape = Literal["box", "sphere", "capsule"]

_GEOM = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
}

# Colour palettes: I.D. objects use saturated primaries, O.O.D. ones pastel / dark tones.
PALETTE_ID = ((0.85, 0.15, 0.15), (0.15, 0.65, 0.2), (0.15, 0.3, 0.85), (0.95, 0.8, 0.1))
PALETTE_OOD = (
    (0.95, 0.55, 0.75),
    (0.5, 0.3, 0.15),
    (0.6, 0.9, 0.9),
    (0.35, 0.1, 0.5),
    (1.0, 0.5, 0.1),
)


@dataclasses.dataclass(frozen=True)
class Appearance:
    """Lighting and background of one variant.

    Attributes:
      floor_rgb1, floor_rgb2: floor checker colours (equal = flat floor).
      wall_rgb1, wall_rgb2: background wall colours (equal = flat wall).
      wall_distance: distance [m] of the back wall in front of the robot.
      light_dir: (3,) direction of the key light.
      light_diffuse: (3,) its colour/intensity.
      ambient: (3,) headlight ambient term.
    """

    floor_rgb1: tuple[float, float, float] = (0.45, 0.5, 0.55)
    floor_rgb2: tuple[float, float, float] = (0.4, 0.45, 0.5)
    wall_rgb1: tuple[float, float, float] = (0.85, 0.85, 0.8)
    wall_rgb2: tuple[float, float, float] = (0.85, 0.85, 0.8)
    wall_distance: float = 2.5
    light_dir: tuple[float, float, float] = (0.0, 0.0, -1.0)
    light_diffuse: tuple[float, float, float] = (0.7, 0.7, 0.7)
    ambient: tuple[float, float, float] = (0.3, 0.3, 0.3)


def _jitter(rng: np.random.Generator, rgb, amount: float) -> tuple[float, float, float]:
    return tuple(float(c) for c in np.clip(np.asarray(rgb) + rng.uniform(-amount, amount, 3), 0, 1))


def sample_appearance(rng: np.random.Generator, split: str) -> Appearance:
    """I.D.: grey floors, light walls, overhead white light (small jitter). O.O.D.: coloured
    checker floors and walls, low coloured side light, dimmer or brighter ambient."""
    if split == "id":
        g = float(rng.uniform(0.4, 0.55))
        return Appearance(
            floor_rgb1=(g, g + 0.05, g + 0.1),
            floor_rgb2=(g - 0.05, g, g + 0.05),
            wall_rgb1=_jitter(rng, (0.85, 0.85, 0.8), 0.05),
            wall_rgb2=_jitter(rng, (0.85, 0.85, 0.8), 0.05),
            wall_distance=float(rng.uniform(2.3, 2.7)),
            light_dir=(float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-0.1, 0.1)), -1.0),
            light_diffuse=(0.7, 0.7, 0.7),
            ambient=(0.3, 0.3, 0.3),
        )
    floors = (((0.55, 0.35, 0.2), (0.35, 0.2, 0.1)), ((0.2, 0.45, 0.25), (0.8, 0.8, 0.75)),
              ((0.15, 0.15, 0.2), (0.6, 0.6, 0.65)))  # fmt: skip
    walls = (((0.6, 0.75, 0.9), (0.4, 0.55, 0.75)), ((0.9, 0.7, 0.5), (0.95, 0.9, 0.8)),
             ((0.3, 0.3, 0.3), (0.5, 0.5, 0.5)))  # fmt: skip
    f, w = floors[rng.integers(len(floors))], walls[rng.integers(len(walls))]
    az = rng.uniform(0, 2 * np.pi)
    tint = rng.uniform(0.6, 1.0, 3)
    return Appearance(
        floor_rgb1=f[0],
        floor_rgb2=f[1],
        wall_rgb1=w[0],
        wall_rgb2=w[1],
        wall_distance=float(rng.uniform(1.6, 3.2)),
        light_dir=(float(np.cos(az)), float(np.sin(az)), float(-rng.uniform(0.3, 0.8))),
        light_diffuse=tuple(float(x) for x in tint * rng.uniform(0.5, 1.0)),
        ambient=tuple([float(rng.uniform(0.1, 0.45))] * 3),
    )


@dataclasses.dataclass(frozen=True)
class Obj:
    """A movable rigid object (one primitive geom on a free body).

    Attributes:
      name: body/geom name in the model (unique).
      label: what people call it ("red cube"): task text and scene-graph node.
      shape: "box", "sphere" or "capsule" (capsules lie along their local x axis).
      size: MuJoCo geom size (box half extents; sphere radius; capsule radius, half-length).
      rgba: colour.
      pos: (3,) resting position of the centre [m] (world).
      yaw: heading [rad].
      mass: [kg].
    """

    name: str
    label: str
    shape: Shape
    size: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    pos: tuple[float, float, float]
    yaw: float = 0.0
    mass: float = 0.1

    def __post_init__(self):
        if self.shape not in _GEOM:
            raise ValueError(
                f"Obj {self.name}: shape must be one of {tuple(_GEOM)}, got {self.shape!r}"
            )
        need = {"box": 3, "sphere": 1, "capsule": 2}[self.shape]
        if len(self.size) != need:
            raise ValueError(f"Obj {self.name}: a {self.shape} needs {need} sizes, got {self.size}")

    @property
    def half_height(self) -> float:
        """Half of the object's vertical extent when resting as placed."""
        return float(self.size[2] if self.shape == "box" else self.size[0])

    @property
    def grasp_width(self) -> float:
        """Width [m] across the object's narrowest horizontal extent (what the jaws close on)."""
        if self.shape == "box":
            return 2 * float(min(self.size[0], self.size[1]))
        return 2 * float(self.size[0])

    @property
    def quat(self) -> np.ndarray:
        """(4,) orientation: yaw, and capsules turned to lie along x."""
        qz = np.array([np.cos(self.yaw / 2), 0, 0, np.sin(self.yaw / 2)])
        if self.shape != "capsule":
            return qz
        qy = np.array([np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0])
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, qz, qy)
        return out


def with_pos(obj: Obj, pos) -> Obj:
    return dataclasses.replace(obj, pos=tuple(float(x) for x in pos))


def add_object(spec: mujoco.MjSpec, obj: Obj) -> mujoco.MjsBody:
    """Add `obj` as a free body (its geom and body share the object's name)."""
    body = spec.worldbody.add_body(name=obj.name, pos=list(obj.pos), quat=list(obj.quat))
    body.add_freejoint(name=f"{obj.name}_free")
    size = list(obj.size) + [0.0] * (3 - len(obj.size))
    body.add_geom(
        name=obj.name,
        type=_GEOM[obj.shape],
        size=size,
        rgba=list(obj.rgba),
        mass=obj.mass,
        contype=1,
        conaffinity=1,
        condim=4,
        friction=[1.2, 0.02, 0.002],
        solref=[0.01, 1],
    )
    return body


def add_box(
    parent: mujoco.MjsBody,
    name: str,
    half: tuple[float, float, float],
    pos,
    rgba,
    *,
    collide: bool = True,
    quat=None,
) -> mujoco.MjsGeom:
    """A box geom (static when `parent` is the world body)."""
    g = parent.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(half),
        pos=list(pos),
        rgba=list(rgba) if len(rgba) == 4 else [*rgba, 1.0],
        contype=1 if collide else 0,
        conaffinity=1 if collide else 0,
    )
    if quat is not None:
        g.quat = list(quat)
    return g


def add_table(spec: mujoco.MjSpec, name: str, center_xy, half_xy, height: float, rgba) -> float:
    """A table (top box + four legs) whose top surface is at `height`; returns that height."""
    t = 0.02
    cx, cy = center_xy
    hx, hy = half_xy
    add_box(spec.worldbody, f"{name}_top", (hx, hy, t), (cx, cy, height - t), rgba)
    leg_h = (height - 2 * t) / 2
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        add_box(spec.worldbody, f"{name}_leg{i}", (0.025, 0.025, leg_h),
                (cx + sx * (hx - 0.04), cy + sy * (hy - 0.04), leg_h), rgba)  # fmt: skip
    return height


def _material(spec: mujoco.MjSpec, name: str, rgb1, rgb2, repeat) -> str:
    spec.add_texture(
        name=f"{name}_tex",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=list(rgb1),
        rgb2=list(rgb2),
        width=64,
        height=64,
    )
    mat = spec.add_material(name=f"{name}_mat", texrepeat=list(repeat))
    textures = list(mat.textures)
    textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"{name}_tex"
    mat.textures = textures
    return f"{name}_mat"


def apply_appearance(spec: mujoco.MjSpec, app: Appearance, *, backdrop: bool = True) -> None:
    """Floor material, key light and ambient; with `backdrop`, the wall material and the back
    and side walls (visual only) of a one-task scene."""
    spec.geom(robot.FLOOR_GEOM).material = _material(
        spec, "floor", app.floor_rgb1, app.floor_rgb2, (12, 12)
    )
    spec.geom(robot.FLOOR_GEOM).size = [6.0, 6.0, 0.05]
    if backdrop:
        wall = _material(spec, "wall", app.wall_rgb1, app.wall_rgb2, (6, 3))
        d = app.wall_distance
        for name, pos, half in (
            ("wall_back", (d, 0, 1.5), (0.02, 4.0, 1.5)),
            ("wall_left", (d / 2 - 0.5, 3.0, 1.5), (d / 2 + 1.5, 0.02, 1.5)),
            ("wall_right", (d / 2 - 0.5, -3.0, 1.5), (d / 2 + 1.5, 0.02, 1.5)),
        ):
            g = add_box(spec.worldbody, name, half, pos, (1, 1, 1, 1), collide=False)
            g.material = wall
    light = spec.light("sun")
    light.dir = list(app.light_dir)
    light.diffuse = list(app.light_diffuse)
    spec.visual.headlight.ambient = list(app.ambient)
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]


@dataclasses.dataclass(frozen=True, kw_only=True)
class SceneVariant:
    """What one sample of a scene looks like. Scenes subclass it with their own fields.

    Attributes:
      split: "id" or "ood".
      seed: the seed it was drawn with.
      appearance: lighting and background.
      objects: movable objects.
      target: name of the object (or fixture) the task is about.
      task_text: the instruction, e.g. "pick up the red cube".
    """

    split: str
    seed: int
    appearance: Appearance
    objects: tuple[Obj, ...]
    target: str
    task_text: str

    def obj(self, name: str) -> Obj:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(
            f"no object {name!r} in this variant (have {[o.name for o in self.objects]})"
        )


class Scene(abc.ABC):
    """A manipulation task: sampler, builder, reset, success detector and scene graph."""

    name: ClassVar[str]
    skill: ClassVar[str]  # the paper's skill this scene trains / evaluates
    episode_seconds: ClassVar[float] = 20.0
    # Event tasks (a button press) succeed once the detector has fired at any step; state tasks
    # (an object lifted, in a bin, a door open) must hold at the end of the episode.
    success_latches: ClassVar[bool] = False
    # A one-task scene stands in front of a visual backdrop; a world with its own walls has none.
    backdrop: ClassVar[bool] = True

    def sample(self, seed: int, split: str = "id") -> SceneVariant:
        """Draw a variant; the same (seed, split) always gives the same variant."""
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        # Separate streams per split, so I.D. seed 3 and O.O.D. seed 3 are unrelated.
        rng = np.random.default_rng(
            [int(seed), SPLITS.index(split), zlib.crc32(self.name.encode())]
        )
        return self._sample(rng, int(seed), split)

    @abc.abstractmethod
    def _sample(self, rng: np.random.Generator, seed: int, split: str) -> SceneVariant: ...

    @abc.abstractmethod
    def _add_fixtures(self, spec: mujoco.MjSpec, variant: SceneVariant) -> None:
        """Static furniture and articulated fixtures (tables, doors, bins, shelves, buttons)."""

    @abc.abstractmethod
    def success(self, model: mujoco.MjModel, data: mujoco.MjData, variant: SceneVariant) -> bool:
        """Whether the task is done, from sim state."""

    @abc.abstractmethod
    def set_success_state(
        self, model: mujoco.MjModel, data: mujoco.MjData, variant: SceneVariant
    ) -> None:
        """Put the sim in a hand-made state where the task is done (tests and docs)."""

    def relations(self, variant: SceneVariant) -> list[dict[str, str]]:
        """Scene-graph edges (subject, relation, object); scenes add their own."""
        return []

    def fixtures(self, variant: SceneVariant) -> list[dict[str, Any]]:
        """Scene-graph nodes for fixtures (receptacles, doors, buttons)."""
        return []

    def spec(self, variant: SceneVariant) -> mujoco.MjSpec:
        """Robot (all collision geoms) + appearance + fixtures + objects, not compiled."""
        spec = robot.robot_spec("full")
        spec.modelname = f"{self.name}_{variant.split}_{variant.seed}"
        for key in list(spec.keys):
            spec.delete(key)  # the robot-only keyframe has the wrong size once objects are added
        apply_appearance(spec, variant.appearance, backdrop=self.backdrop)
        self._add_fixtures(spec, variant)
        for obj in variant.objects:
            add_object(spec, obj)
        return spec

    def build(self, variant: SceneVariant) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """Compile the variant; the model gets a full-size HOME keyframe (robot standing)."""
        model = self.keyed_spec(variant).compile()
        data = mujoco.MjData(model)
        self.reset(model, data, variant)
        return model, data

    def keyed_spec(self, variant: SceneVariant) -> mujoco.MjSpec:
        """`spec(variant)` with the full-size HOME keyframe (what `build` compiles)."""
        spec = self.spec(variant)
        model = spec.compile()
        robot_model = robot.load_model("full")
        qpos = model.qpos0.copy()
        for j in range(robot_model.njnt):
            name = robot_model.joint(j).name
            n = {0: 7, 1: 4, 2: 1, 3: 1}[int(robot_model.jnt_type[j])]
            src = robot_model.jnt_qposadr[j]
            dst = model.jnt_qposadr[model.joint(name).id]
            qpos[dst : dst + n] = robot.default_qpos(robot_model)[src : src + n]
        ctrl = np.zeros(model.nu)
        for a in range(robot_model.nu):
            ctrl[model.actuator(robot_model.actuator(a).name).id] = robot.default_ctrl(robot_model)[
                a
            ]
        spec.add_key(name=robot.HOME_KEY, qpos=qpos, ctrl=ctrl)
        return spec

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, variant: SceneVariant) -> None:
        """Robot standing at the origin, objects at rest where the variant puts them."""
        mujoco.mj_resetDataKeyframe(model, data, model.key(robot.HOME_KEY).id)
        root = model.jnt_qposadr[model.joint(robot.ROOT_JOINT).id]
        data.qpos[root + 2] = robot.STANDING_HEIGHT
        mujoco.mj_forward(model, data)

    def task_texts(self, variant: SceneVariant) -> tuple[str, ...]:
        """The skill's text arguments, exactly as the planner passes them at deploy: the object
        words of the skill this scene trains (`skills.registry` text_args, in order), never the
        instruction. One source for the texts recorded with demonstrations, their relabelling
        (`skills.data.relabel`) and the deploy request (`skills.data.texts`). Default: the
        target's label ("red cube"), the `object` of the pick skill.
        """
        try:
            label = variant.obj(variant.target).label
        except KeyError:
            label = variant.target.replace("_", " ")
        return (label,)

    def scene_graph(self, variant: SceneVariant) -> dict[str, Any]:
        """JSON-able description: objects (label, shape, position), fixtures, relations, task."""
        return {
            "scene": self.name,
            "skill": self.skill,
            "split": variant.split,
            "seed": variant.seed,
            "task": variant.task_text,
            "target": variant.target,
            "objects": [
                {
                    "name": o.name,
                    "label": o.label,
                    "shape": o.shape,
                    "position": [round(float(x), 3) for x in o.pos],
                    "color": [round(float(x), 2) for x in o.rgba[:3]],
                }
                for o in variant.objects
            ],
            "fixtures": self.fixtures(variant),
            "relations": self.relations(variant),
        }


# ------------------------------------------------------------------------------------------------
# Small state helpers shared by the scenes' success detectors.
# ------------------------------------------------------------------------------------------------


def body_pos(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    return data.xpos[model.body(name).id].copy()


def set_free_pose(model: mujoco.MjModel, data: mujoco.MjData, name: str, pos, quat=None) -> None:
    """Teleport a free body (named `name`, joint `name_free`) and zero its velocity."""
    j = model.joint(f"{name}_free").id
    a, v = model.jnt_qposadr[j], model.jnt_dofadr[j]
    data.qpos[a : a + 3] = pos
    if quat is not None:
        data.qpos[a + 3 : a + 7] = quat
    data.qvel[v : v + 6] = 0.0


def joint_qpos(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> float:
    return float(data.qpos[model.jnt_qposadr[model.joint(name).id]])


def set_joint_qpos(model: mujoco.MjModel, data: mujoco.MjData, name: str, value: float) -> None:
    data.qpos[model.jnt_qposadr[model.joint(name).id]] = value


def held(model: mujoco.MjModel, data: mujoco.MjData, name: str, radius: float = 0.07) -> bool:
    """Whether object `name` is within `radius` of the EE site (between the jaws)."""
    ee = data.site_xpos[model.site(robot.EE_SITE).id]
    return bool(np.linalg.norm(body_pos(model, data, name) - ee) < radius)


def place_in_gripper(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> None:
    """Hand-made grasp: put object `name` at the EE site (between the jaws) and recompute."""
    mujoco.mj_forward(model, data)
    ee = data.site_xpos[model.site(robot.EE_SITE).id].copy()
    set_free_pose(model, data, name, ee)
    mujoco.mj_forward(model, data)
