"""The artifact manifest: typed, frozen records of everything a deploy-time caller must know.

`manifest.json` is the one file a reader in any language needs to call an artifact: what was
exported (function blobs, their inputs and outputs with a symbolic batch dim), from which build
(git commit, config hash, jax/jaxlib, serialization and calling-convention versions, platforms),
for which robot (joint names in policy order, the Unitree SDK motor order and the index map
between them, default pose, action scale, limits, gains, control dt), within which deploy limits
(`safety`: the joint position / speed / torque limits, the target step per tick, the tilt and
trunk-height limits the safety layer enforces, chosen by the exporter, never by deploy code),
with which cameras and action chunking. Parsing is strict: every field is type-checked against these dataclasses and a
bad value raises `ArtifactError` naming the file and the dotted field path, so a broken artifact
fails at load and never at the first control tick.

Exporter ABI (what `write_artifact` requires of every exported function): it is exported as
`f(params, inputs) -> outputs`, three flat dicts of arrays keyed by name. `params` are the
weights (stored as `<function>.safetensors`, passed as arguments so the StableHLO stays small),
`inputs` and `outputs` are named tensors; names with the prefix `carry/` are recurrent state
that a deploy loop feeds from outputs back into inputs (the WBC's observation history).
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from typing import Any, Literal

# 2: the `safety` section (schema 1 had none; its artifacts are refused with a re-export hint).
SCHEMA_VERSION = 2
MANIFEST_FILE = "manifest.json"
CARRY_PREFIX = "carry/"

Dim = int | str  # a symbolic dim ("B") is a string


class ArtifactError(ValueError):
    """A bad artifact: names the file and the field (dotted path) that is wrong."""

    def __init__(self, file: str, field: str, message: str):
        self.file, self.field = file, field
        super().__init__(f"{file}: {field}: {message}")


@dataclasses.dataclass(frozen=True)
class TensorSpec:
    """One named input or output: shape entries are ints or symbol names (a batch dim)."""

    name: str
    shape: tuple[Dim, ...]
    dtype: str


@dataclasses.dataclass(frozen=True)
class FunctionSpec:
    """One exported function: its blob, weights and golden files and its named signature."""

    blob: str  # serialized jax.export.Exported
    weights: str  # safetensors of the `params` argument
    golden: str  # npz of golden inputs ("in/<name>") and outputs ("out/<name>")
    params: tuple[TensorSpec, ...]
    inputs: tuple[TensorSpec, ...]
    outputs: tuple[TensorSpec, ...]
    golden_atol: float = 1e-5
    golden_rtol: float = 1e-5


@dataclasses.dataclass(frozen=True)
class BuildInfo:
    """Where the artifact came from and which jax can run it."""

    git_commit: str
    config_hash: str  # sha256 of the canonical JSON of the training config
    jax_version: str
    jaxlib_version: str
    # [min, max) of jax versions that may load the blobs: jax.export promises backward
    # compatibility (newer jax reads older blobs) for a window, not forward compatibility.
    jax_window: tuple[str, str]
    serialization_version: int  # jax.export flatbuffer schema the blobs were written with
    calling_convention_version: int
    platforms: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    """The robot a policy was trained for, in policy joint order unless a name says SDK.

    `sdk_joints` are our joint names in the Unitree SDK motor order (B1 `FR_0..RL_2`, then Z1
    `joint1..6`), `sdk_motors` the SDK's names for them; `policy_to_sdk[i]` is the policy index of
    SDK motor i, so `sdk_vector = policy_vector[policy_to_sdk]`.
    """

    policy_joints: tuple[str, ...]
    sdk_joints: tuple[str, ...]
    sdk_motors: tuple[str, ...]
    policy_to_sdk: tuple[int, ...]
    default_pose: tuple[float, ...]
    action_scale: tuple[float, ...]
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    dq_max: tuple[float, ...]
    tau_max: tuple[float, ...]
    kp: tuple[float, ...]
    kd: tuple[float, ...]
    control_dt: float


@dataclasses.dataclass(frozen=True)
class SafetySpec:
    """The deploy limits an artifact was exported with, policy joint order: what
    `runtime.safety.SafetyConfig.from_manifest` enforces. Every joint limit lies within the
    robot's own (`RobotSpec`: its MJCF range, rated speed and effort), so a safety section can
    only tighten what the hardware allows.

    Attributes:
      q_min, q_max: joint targets are clamped to [q_min, q_max] [rad].
      dq_max: joint speed targets are clamped to it, and a measured speed over the safety
        layer's `overspeed` x dq_max damps [rad/s].
      tau_max: the PD torque a target may ask for at the measured state [N m].
      max_target_step: largest change of a joint target per control tick [rad] (LeRobot's
        `max_relative_target`): one number for every joint, or one per policy joint (a gait
        moves the leg targets far more per tick than an arm should move).
      max_tilt: trunk z axis to world z angle beyond which the robot damps [rad].
      min_base_height: trunk height (the state estimator's) under the policy below which the
        robot damps, as a fall [m]; None: the artifact asks for no height rule.
    """

    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    dq_max: tuple[float, ...]
    tau_max: tuple[float, ...]
    max_target_step: float | tuple[float, ...]
    max_tilt: float
    min_base_height: float | None


@dataclasses.dataclass(frozen=True)
class CameraSpec:
    """One camera input: image = (uint8 / 255 - mean) / std, channels RGB, (H, W, 3)."""

    name: str
    height: int
    width: int
    mean: tuple[float, float, float]
    std: tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class ChunkSpec:
    """ACT-style action chunking of a skill and its end signal (the fields of skills.act's
    `n_action_steps`, `temporal_ensemble_coeff`, `end_tau` and `end_window`)."""

    chunk_size: int
    action_steps: int  # actions executed per chunk query (1 with temporal ensembling)
    # ACT's ensembling weights w_i = exp(-coeff * i), i = 0 the oldest prediction; None = off.
    ensemble_coeff: float | None
    end_threshold: float  # the skill ends once the end probability > threshold ...
    end_consecutive: int  # ... on this many consecutive predictions (a lower one resets)


@dataclasses.dataclass(frozen=True)
class Manifest:
    """The whole of `manifest.json`."""

    schema_version: int
    kind: Literal["wbc", "skill", "test"]
    name: str
    entry: str  # the function `Artifact.__call__` runs
    build: BuildInfo
    functions: dict[str, FunctionSpec]
    files: dict[str, str]  # every file of the artifact but the manifest -> sha256 hex
    robot: RobotSpec | None = None
    safety: SafetySpec | None = None  # required with a robot section (`check_safety`)
    cameras: tuple[CameraSpec, ...] = ()
    chunking: ChunkSpec | None = None


def to_json(manifest: Manifest) -> str:
    return json.dumps(dataclasses.asdict(manifest), indent=2, sort_keys=True) + "\n"


def from_json(text: str, file: str = MANIFEST_FILE) -> Manifest:
    """Parse and type-check a manifest; every error names `file` and the field path."""
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as e:
        raise ArtifactError(file, "<root>", f"not JSON ({e})") from None
    if not isinstance(raw, dict):
        raise ArtifactError(file, "<root>", "must be a JSON object")
    version = raw.get("schema_version")
    if version != SCHEMA_VERSION:
        hint = " (schema 1 has no safety section: re-export the artifact)" if version == 1 else ""
        raise ArtifactError(
            file,
            "schema_version",
            f"unknown schema {version!r}; this runtime reads {SCHEMA_VERSION}{hint}",
        )
    manifest = _parse(Manifest, raw, file, "")
    _check_consistency(manifest, file)
    return manifest


def _parse(tp: Any, value: Any, file: str, path: str) -> Any:
    """Convert JSON `value` to type `tp`, raising ArtifactError at `path` on any mismatch."""
    where = path or "<root>"
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ArtifactError(file, where, f"expected an object, got {type(value).__name__}")
        hints = typing.get_type_hints(tp)
        fields = {f.name: f for f in dataclasses.fields(tp)}
        unknown = sorted(set(value) - set(fields))
        if unknown:
            raise ArtifactError(file, f"{path}.{unknown[0]}".lstrip("."), "unknown field")
        kwargs = {}
        for name, f in fields.items():
            sub = f"{path}.{name}".lstrip(".")
            if name not in value:
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                    raise ArtifactError(file, sub, "missing")
                continue
            kwargs[name] = _parse(hints[name], value[name], file, sub)
        return tp(**kwargs)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(options) < len(typing.get_args(tp)):  # Optional: keep the inner field's error
            return None if value is None else _parse(options[0], value, file, path)
        for option in options:
            try:
                return _parse(option, value, file, path)
            except ArtifactError:
                continue
        raise ArtifactError(file, where, f"{value!r} is none of {tp}")
    if origin is Literal:
        if value not in typing.get_args(tp):
            raise ArtifactError(file, where, f"{value!r} not one of {typing.get_args(tp)}")
        return value
    if origin is tuple:
        if not isinstance(value, list):
            raise ArtifactError(file, where, f"expected a list, got {type(value).__name__}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_parse(args[0], v, file, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ArtifactError(file, where, f"expected {len(args)} entries, got {len(value)}")
        return tuple(
            _parse(a, v, file, f"{path}[{i}]")
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if origin is dict:
        if not isinstance(value, dict):
            raise ArtifactError(file, where, f"expected an object, got {type(value).__name__}")
        _, vt = typing.get_args(tp)
        return {k: _parse(vt, v, file, f"{path}.{k}") for k, v in value.items()}
    if tp is type(None):
        if value is not None:
            raise ArtifactError(file, where, f"expected null, got {value!r}")
        return None
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ArtifactError(file, where, f"expected a number, got {value!r}")
        return float(value)
    if tp in (int, str, bool):
        if not isinstance(value, tp) or (tp is int and isinstance(value, bool)):
            raise ArtifactError(file, where, f"expected {tp.__name__}, got {value!r}")
        return value
    raise TypeError(f"manifest parser has no rule for {tp}")  # a bug in this module


def _check_consistency(m: Manifest, file: str) -> None:
    """Cross-field rules that types alone cannot state."""
    if m.entry not in m.functions:
        raise ArtifactError(file, "entry", f"{m.entry!r} is not in functions {sorted(m.functions)}")
    for fname, fn in m.functions.items():
        for role in ("blob", "weights", "golden"):
            ref = getattr(fn, role)
            if ref not in m.files:
                raise ArtifactError(file, f"functions.{fname}.{role}", f"{ref!r} not in files")
    if m.robot is not None:
        check_robot(m.robot, file)
        if m.safety is None:
            raise ArtifactError(file, "safety", "missing: an artifact for a robot needs its limits")
        check_safety(m.safety, m.robot, file)
    elif m.safety is not None:
        raise ArtifactError(file, "safety", "needs a robot section to check its limits against")
    c = m.chunking
    if c is not None and not 0 < c.action_steps <= c.chunk_size:
        raise ArtifactError(file, "chunking.action_steps", "must be in [1, chunk_size]")
    if c is not None and c.ensemble_coeff is not None and c.action_steps != 1:
        raise ArtifactError(
            file, "chunking.ensemble_coeff", "ensembling queries every step: action_steps 1"
        )


def check_robot(r: RobotSpec, file: str = MANIFEST_FILE) -> None:
    """The index map must follow from the names, and every per-joint list must have one entry
    per policy joint: a reordered SDK list with a stale map would drive the wrong motors."""
    n = len(r.policy_joints)
    if sorted(r.sdk_joints) != sorted(r.policy_joints):
        raise ArtifactError(file, "robot.sdk_joints", "must be a permutation of policy_joints")
    if len(r.sdk_motors) != len(r.sdk_joints):
        raise ArtifactError(file, "robot.sdk_motors", "needs one SDK name per sdk_joints entry")
    expected = tuple(r.policy_joints.index(name) for name in r.sdk_joints)
    if r.policy_to_sdk != expected:
        raise ArtifactError(
            file, "robot.policy_to_sdk", f"{r.policy_to_sdk} does not follow from the names"
        )
    for name in ("default_pose", "action_scale", "q_min", "q_max", "dq_max", "tau_max", "kp", "kd"):
        if len(getattr(r, name)) != n:
            raise ArtifactError(file, f"robot.{name}", f"needs {n} entries (one per policy joint)")
    if any(lo >= hi for lo, hi in zip(r.q_min, r.q_max, strict=True)):
        raise ArtifactError(file, "robot.q_min", "must be below q_max for every joint")
    if r.control_dt <= 0:
        raise ArtifactError(file, "robot.control_dt", "must be > 0")


def check_safety(s: SafetySpec, r: RobotSpec, file: str = MANIFEST_FILE) -> None:
    """Every limit finite (JSON admits NaN, and a NaN bound disables a clamp), one entry per
    joint, and within the robot's own limits; thresholds in their physical ranges."""
    n = len(r.policy_joints)
    for name in ("q_min", "q_max", "dq_max", "tau_max"):
        values = getattr(s, name)
        if len(values) != n:
            raise ArtifactError(file, f"safety.{name}", f"needs {n} entries (one per policy joint)")
        for i, v in enumerate(values):
            if not math.isfinite(v):
                raise ArtifactError(file, f"safety.{name}[{i}]", f"must be finite, got {v}")
    for i, (lo, hi, rlo, rhi) in enumerate(zip(s.q_min, s.q_max, r.q_min, r.q_max, strict=True)):
        joint = r.policy_joints[i]
        if lo < rlo or lo >= hi:
            raise ArtifactError(
                file, f"safety.q_min[{i}]", f"{lo} for {joint} outside [{rlo}, q_max {hi})"
            )
        if hi > rhi:
            raise ArtifactError(
                file, f"safety.q_max[{i}]", f"{hi} for {joint} above the robot's {rhi}"
            )
    for name in ("dq_max", "tau_max"):
        for i, (v, rv) in enumerate(zip(getattr(s, name), getattr(r, name), strict=True)):
            if not 0 < v <= rv:
                raise ArtifactError(
                    file, f"safety.{name}[{i}]", f"{v} for {r.policy_joints[i]} outside (0, {rv}]"
                )
    # A step over the widest joint range would clamp nothing.
    widest = max(hi - lo for lo, hi in zip(s.q_min, s.q_max, strict=True))
    steps = s.max_target_step
    if isinstance(steps, tuple):
        if len(steps) != n:
            raise ArtifactError(
                file, "safety.max_target_step", f"needs 1 or {n} entries (one per policy joint)"
            )
        named = [(f"safety.max_target_step[{i}]", v) for i, v in enumerate(steps)]
    else:
        named = [("safety.max_target_step", steps)]
    for field, v in named:
        if not 0 < v <= widest:
            raise ArtifactError(file, field, f"{v} rad outside (0, {widest:.3f}]")
    if not 0 < s.max_tilt <= math.pi / 2:  # beyond 90 degrees the trunk is upside down
        raise ArtifactError(file, "safety.max_tilt", f"{s.max_tilt} rad outside (0, pi/2]")
    h = s.min_base_height
    if h is not None and not (math.isfinite(h) and 0 <= h < 2.0):
        raise ArtifactError(file, "safety.min_base_height", f"{h} m outside [0, 2)")
