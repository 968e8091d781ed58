"""The corpus generator: rendered scenes with per-object captions and segmentation masks.

A *template* is one sampled scene (`envs.scenes`: its fixtures, floor, walls and lighting) compiled
with `max_objects` spare geoms and a free camera; many samples are rendered from one template by
rewriting those geoms (shape, size, colour, pose), the robot's base pose (head viewpoints) or the
free camera (close-up wrist-style viewpoints) and the key light in the compiled model. Building a
`mujoco.Renderer` costs far more than a render, hence templates rather than one model per image.

Objects stand where the scene puts its own objects (tables, shelf boards, the ground beside a
bin) plus clutter around them, so placements look like the scenes'. Pixels come from MuJoCo's
segmentation render (geom ids): each captioned slot (objects, then visible fixtures) gets a label
in a per-image label map, 0 being background.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import mujoco
import numpy as np

from envs import robot
from envs.render import ensure_headless_gl
from envs.scenes.registry import SCENES, make_scene
from skills.encoders.simclip import vocab

_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
}
_CAM = "corpus_cam"
_HIDDEN_Z = -5.0  # unused object geoms sit under the floor


@dataclasses.dataclass(frozen=True)
class CorpusConfig:
    """What the generator draws.

    Attributes:
      image_size: square render side [px].
      max_slots: captioned slots per image (objects first, then visible fixtures).
      max_objects: object geoms per template (scene slots plus clutter).
      samples_per_template: renders per compiled scene.
      wrist_prob: share of close-up free-camera views (the rest are the robot's head camera).
      min_pixels: a slot with fewer visible pixels is not captioned.
      named_color_prob: how often a fixed-name kind ("tennis ball") gets its colour named.
      split: "train" (held-out colour-kind pairs never appear) or "heldout" (slot 0 is one).
    """

    image_size: int = 128
    max_slots: int = 6
    max_objects: int = 5
    samples_per_template: int = 24
    wrist_prob: float = 0.35
    min_pixels: int = 12
    named_color_prob: float = 0.3
    split: str = "train"

    def __post_init__(self):
        if self.split not in ("train", "heldout"):
            raise ValueError(f"split must be 'train' or 'heldout', got {self.split!r}")
        if self.max_objects > self.max_slots or self.max_slots > 254:
            raise ValueError("need max_objects <= max_slots <= 254 (labels are uint8)")


@dataclasses.dataclass(frozen=True)
class Sample:
    """One render.

    Attributes:
      image: (S, S, 3) uint8 RGB.
      labels: (S, S) uint8, 0 background, k + 1 for slot k.
      name_id: (K,) index into `vocab.KIND_NAMES + vocab.FIXTURE_NAMES`, -1 for an empty slot.
      color_id: (K,) index into `vocab.COLOR_NAMES` of the object's colour, -1 for fixtures.
      named_color: (K,) whether the caption names the colour.
      captions: K strings ("" for an empty slot).
      camera: "head" or "wrist".
    """

    image: np.ndarray
    labels: np.ndarray
    name_id: np.ndarray
    color_id: np.ndarray
    named_color: np.ndarray
    captions: tuple[str, ...]
    camera: str


ALL_NAMES: tuple[str, ...] = vocab.KIND_NAMES + vocab.FIXTURE_NAMES


@dataclasses.dataclass(frozen=True)
class _Drawn:
    kind: vocab.Kind
    color: str
    named_color: bool
    size: tuple[float, ...]
    size_word: str


def _draw_object(rng: np.random.Generator, cfg: CorpusConfig, force_held_out: bool) -> _Drawn:
    """A kind, colour and size; held-out pairs only when forced, never in the train split."""
    for _ in range(1000):
        kind = vocab.KINDS[int(rng.integers(len(vocab.KINDS)))]
        color = vocab.COLOR_NAMES[int(rng.integers(len(vocab.COLOR_NAMES)))]
        if force_held_out and not kind.colored:
            continue
        if vocab.is_held_out(color, kind.name) != force_held_out:
            if force_held_out or cfg.split == "train":
                continue
        scale = float(rng.uniform(0.75, 1.35))
        word = "small" if scale < 0.85 else "large" if scale > 1.25 else ""
        named = force_held_out or (kind.colored and rng.random() > 0.1)
        named = named or (not kind.colored and rng.random() < cfg.named_color_prob)
        size = tuple(float(s) * scale for s in kind.size)
        return _Drawn(kind, color, bool(named), size, word if rng.random() < 0.5 else "")
    raise RuntimeError("could not draw an object under the held-out constraint")


def _half_height(shape: str, size: tuple[float, ...], upright: bool) -> float:
    if shape in ("box", "ellipsoid"):
        return size[2]
    if shape == "sphere":
        return size[0]
    if shape == "capsule":
        return size[0] + size[1] if upright else size[0]
    return size[1] if upright else size[0]  # cylinder


def _quat(yaw: float, shape: str, upright: bool) -> np.ndarray:
    """Yaw, and long axes (capsule, cylinder) laid along x unless upright."""
    qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    if upright or shape not in ("capsule", "cylinder"):
        return qz
    qy = np.array([np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0])
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, qz, qy)
    return out


def _look_at_quat(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera quaternion looking from `eye` at `target` (MuJoCo cameras look along -z)."""
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    mat = np.stack([right, up, -fwd], axis=1)  # columns: camera x, y, z in world
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.reshape(-1))
    return quat


class _Template:
    """One compiled scene with spare object geoms, its renderer and its surfaces."""

    def __init__(self, rng: np.random.Generator, cfg: CorpusConfig):
        name = SCENES[int(rng.integers(len(SCENES)))]
        scene = make_scene(name)
        split = "ood" if rng.random() < 0.5 else "id"
        variant = scene.sample(int(rng.integers(2**31 - 1)), split)
        # Where the scene's own objects rest: (x, y, surface z); scenes without movable objects
        # (door, button) get objects on the ground in front of the robot.
        self.slots = [(o.pos[0], o.pos[1], o.pos[2] - o.half_height) for o in variant.objects]
        if not self.slots:
            self.slots = [(float(rng.uniform(0.5, 0.75)), float(rng.uniform(-0.25, 0.25)), 0.0)]
        self.on_shelf = name == "shelf_rearrange"
        spec = scene.spec(dataclasses.replace(variant, objects=()))
        for i in range(cfg.max_objects):
            spec.worldbody.add_geom(
                name=f"corpus_obj{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02, 0, 0],
                pos=[0, 0, _HIDDEN_Z], contype=0, conaffinity=0, group=0,
            )  # fmt: skip
        spec.worldbody.add_camera(name=_CAM, pos=[0, 0, 1], fovy=58.0)
        ensure_headless_gl()
        self.model = spec.compile()
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, cfg.image_size)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, cfg.image_size)
        self.data = mujoco.MjData(self.model)
        self._home_qpos()
        self.obj_geoms = [self.model.geom(f"corpus_obj{i}").id for i in range(cfg.max_objects)]
        names = [self.model.geom(g).name for g in range(self.model.ngeom)]
        self.fixtures = []
        for prefix, fixture in vocab.FIXTURES:
            ids = [g for g, n in enumerate(names) if n.startswith(prefix)]
            if ids and fixture not in (f for f, _ in self.fixtures):
                self.fixtures.append((fixture, np.asarray(ids)))
        self.light = self.model.light("sun").id
        self.light_dir = self.model.light_dir[self.light].copy()
        self.renderer = mujoco.Renderer(self.model, cfg.image_size, cfg.image_size)
        self.option = segmentation_option()

    def _home_qpos(self) -> None:
        robot_model = robot.load_model("full")
        home = robot.default_qpos(robot_model)
        qpos = self.model.qpos0.copy()
        for j in range(robot_model.njnt):
            n = {0: 7, 1: 4, 2: 1, 3: 1}[int(robot_model.jnt_type[j])]
            src = robot_model.jnt_qposadr[j]
            dst = self.model.jnt_qposadr[self.model.joint(robot_model.joint(j).name).id]
            qpos[dst : dst + n] = home[src : src + n]
        root = self.model.jnt_qposadr[self.model.joint(robot.ROOT_JOINT).id]
        qpos[root + 2] = robot.STANDING_HEIGHT
        self.home = qpos
        self.root = root

    def close(self) -> None:
        self.renderer.close()


def _place(rng: np.random.Generator, tpl: _Template, drawn: list[_Drawn]) -> list[np.ndarray]:
    """(x, y, surface z) per object: scene slots first, clutter beside them, kept apart."""
    out: list[np.ndarray] = []
    for i, d in enumerate(drawn):
        base = np.asarray(tpl.slots[i % len(tpl.slots)], float)
        radius = float(np.hypot(*d.size[:2])) if len(d.size) > 1 else d.size[0]
        for _ in range(60):
            jitter = rng.uniform(-0.1, 0.1, 2) * (0.3 if i < len(tpl.slots) else 1.0)
            if tpl.on_shelf:
                jitter[0] *= 0.2  # shelf boards are shallow
            p = base + np.array([jitter[0], jitter[1], 0.0])
            if all(np.linalg.norm(p[:2] - q[:2]) > radius + q[3] + 0.01 for q in out):
                out.append(np.array([*p, radius]))
                break
    return out


def _set_objects(rng, tpl: _Template, drawn: list[_Drawn], places: list[np.ndarray]) -> None:
    m = tpl.model
    for g in tpl.obj_geoms:
        m.geom_pos[g] = (0.0, 0.0, _HIDDEN_Z)
    for g, d, p in zip(tpl.obj_geoms, drawn, places, strict=False):
        upright = d.kind.shape == "cylinder" or rng.random() < 0.3
        size = list(d.size) + [0.0] * (3 - len(d.size))
        m.geom_type[g] = _TYPES[d.kind.shape]
        m.geom_size[g] = size
        m.geom_rbound[g] = float(np.linalg.norm(size)) + 0.05
        rgb = np.clip(np.asarray(vocab.COLORS[d.color]) + rng.uniform(-0.05, 0.05, 3), 0, 1)
        m.geom_rgba[g] = (*rgb, 1.0)
        z = p[2] + _half_height(d.kind.shape, d.size, upright) + 0.001
        m.geom_pos[g] = (p[0], p[1], z)
        m.geom_quat[g] = _quat(float(rng.uniform(-np.pi, np.pi)), d.kind.shape, upright)


def _set_view(rng: np.random.Generator, tpl: _Template, places, wrist: bool) -> int:
    """Robot base jitter (head camera) or a close-up free camera; returns the camera id."""
    m, d = tpl.model, tpl.data
    d.qpos[:] = tpl.home
    r = tpl.root
    yaw = rng.uniform(-0.25, 0.25)
    d.qpos[r : r + 3] += (rng.uniform(-0.08, 0.05), rng.uniform(-0.08, 0.08), rng.uniform(-0.03, 0))
    pitch = rng.uniform(0.0, 0.3)  # nose down: the head camera alone sees little of the ground
    qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    qy = np.array([np.cos(pitch / 2), 0, np.sin(pitch / 2), 0])
    mujoco.mju_mulQuat(d.qpos[r + 3 : r + 7], qz, qy)
    m.light_dir[tpl.light] = tpl.light_dir + rng.uniform(-0.3, 0.3, 3)
    cam = m.camera(robot.HEAD_CAMERA).id
    if wrist and places:
        target = places[int(rng.integers(len(places)))][:3] + rng.uniform(-0.03, 0.03, 3)
        dist, elev = rng.uniform(0.18, 0.4), rng.uniform(0.6, 1.45)
        az = np.pi + rng.uniform(-1.0, 1.0)  # from the robot's side, looking forward-down
        eye = target + dist * np.array(
            [np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)]
        )
        cam = m.camera(_CAM).id
        m.cam_pos[cam] = eye
        m.cam_quat[cam] = _look_at_quat(eye, target)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_camlight(m, d)
    return cam


def render_segmented(
    renderer: mujoco.Renderer, data: mujoco.MjData, cam: int, option: mujoco.MjvOption
) -> tuple[np.ndarray, np.ndarray]:
    """RGB (S, S, 3) uint8 and the geom id of every pixel (S, S) int32 (-1: no geom)."""
    renderer.update_scene(data, camera=cam, scene_option=option)
    rgb = renderer.render().copy()
    renderer.enable_segmentation_rendering()
    renderer.update_scene(data, camera=cam, scene_option=option)
    seg = renderer.render().copy()
    renderer.disable_segmentation_rendering()
    geom = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
    return rgb, geom


def segmentation_option() -> mujoco.MjvOption:
    """The policy cameras' scene option: sites hidden (as `envs.render.CameraRenderer`)."""
    option = mujoco.MjvOption()
    option.sitegroup[:] = 0
    return option


def _sample(rng: np.random.Generator, tpl: _Template, cfg: CorpusConfig) -> Sample | None:
    n = int(rng.integers(1, cfg.max_objects + 1))
    drawn = [_draw_object(rng, cfg, cfg.split == "heldout" and i == 0) for i in range(n)]
    places = _place(rng, tpl, drawn)
    drawn = drawn[: len(places)]
    _set_objects(rng, tpl, drawn, places)
    wrist = rng.random() < cfg.wrist_prob
    rgb, geom = render_segmented(
        tpl.renderer, tpl.data, _set_view(rng, tpl, places, wrist), tpl.option
    )
    k = cfg.max_slots
    labels = np.zeros(geom.shape, np.uint8)
    name_id, color_id = np.full(k, -1, np.int16), np.full(k, -1, np.int16)
    named, captions = np.zeros(k, bool), [""] * k
    slot = 0
    candidates = [(tpl.obj_geoms[i : i + 1], d) for i, d in enumerate(drawn)]
    candidates += [(ids, name) for name, ids in tpl.fixtures]
    for ids, what in candidates:
        mask = np.isin(geom, ids)
        if mask.sum() < cfg.min_pixels or slot >= k:
            if slot == 0 and isinstance(what, _Drawn) and cfg.split == "heldout":
                return None  # the held-out object must be seen
            continue
        labels[mask] = slot + 1
        if isinstance(what, _Drawn):
            key = vocab.object_key(what.color if what.named_color else None, what.kind.name)
            name_id[slot] = ALL_NAMES.index(what.kind.name)
            color_id[slot] = vocab.COLOR_NAMES.index(what.color)
            named[slot] = what.named_color
            captions[slot] = vocab.caption(rng, key, what.size_word)
        else:
            name_id[slot] = ALL_NAMES.index(what)
            captions[slot] = vocab.caption(rng, what)
        slot += 1
    if slot == 0 or name_id[0] >= len(vocab.KIND_NAMES):
        return None  # nothing (or only furniture) in view: draw again
    camera = "wrist" if wrist else "head"
    return Sample(rgb, labels, name_id, color_id, named, tuple(captions), camera)


def generate(seed: int, n: int, cfg: CorpusConfig) -> Iterator[Sample]:
    """`n` samples, deterministic in `seed` (on one renderer backend)."""
    rng = np.random.default_rng([seed, 0 if cfg.split == "train" else 1])
    made = 0
    while made < n:
        tpl = _Template(rng, cfg)
        try:
            for _ in range(cfg.samples_per_template):
                s = _sample(rng, tpl, cfg)
                if s is not None:
                    made += 1
                    yield s
                    if made == n:
                        return
        finally:
            tpl.close()
