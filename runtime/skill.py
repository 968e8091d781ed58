"""A learned skill at deploy: an exported skill artifact queried once per control step.

The skill ABI, by function and input/output name (batch dim B first, B = 1 here):

- `chunk` (the entry): inputs `image/<camera>` (B, H, W, 3) float32 from `camera_input` (one per
  manifest camera), `proprio` (B, S) float32, `text_emb` (B, N, D) float32; outputs `actions`
  (B, k, A), denormalised, and `end_prob` (B, k), the probability that the skill has ended.
- `text`: input `tokens` (B, L) int32 CLIP ids; output `text_emb` (B, D). The artifact carries
  the tokenizer's merges file (`runtime.tokenizer.VOCAB_FILE`), so any object word the planner
  passes becomes tokens here, with no training code.

`ChunkExecutor` is the deploy-time chunk logic of the manifest's `chunking`: with
`ensemble_coeff` (the exporter's default, ACT's deployment), a chunk is predicted every step and
the overlapping predictions are averaged (`TemporalEnsembler`); without, a chunk is predicted
every `action_steps` steps and executed in order. The end rule (`EndDetector`: `end_consecutive`
predictions in a row above `end_threshold` stop the skill) is fed once per step: when ensembling,
the newest prediction's end probability for the current step, not the ensembled one. The end
head classifies the current state (the demo's last n frames), and only the newest chunk has seen
it: the ensemble mixes in chunks made up to k steps ago (k = 100 frames is 4 s at 25 Hz, nearly
uniform weights at m = 0.01), which would delay the stop by seconds and let one low prediction
fail to reset the count. Without ensembling, each executed step's end probability is fed.

`SKILL_FILE` (skill.json, one of the artifact's hashed files) says what the manifest cannot:
the proprio kind of the `proprio` input ("robot": `envs.robot.proprio_from_qpos`, built here from
a driver's `RobotState` by `proprio_from_state`; "robot_hand": that and `envs.robot.hand_position`;
"qpos": a raw vector of another robot) and the
rate the skill acts at (`fps`: one action per recorded frame of its training data; hold each
action for `hold_steps(fps, control_hz)` control steps). Artifacts without it read as
("qpos", fps unknown).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from envs import robot
from runtime.artifact import Artifact
from runtime.end_signal import EndDetector
from runtime.ensemble import TemporalEnsembler
from runtime.manifest import ArtifactError, ChunkSpec
from runtime.policy import camera_input
from runtime.robot_io import RobotState
from runtime.tokenizer import VOCAB_FILE, ClipTokenizer

CHUNK_FN, TEXT_FN = "chunk", "text"
IMAGE_PREFIX, PROPRIO, TEXT_EMB, TOKENS = "image/", "proprio", "text_emb", "tokens"
ACTIONS, END_PROB = "actions", "end_prob"
SKILL_FILE = "skill.json"

Chunk = tuple[np.ndarray, np.ndarray]  # actions (k, A), end probabilities (k,)


def hold_steps(fps: float | None, control_hz: float) -> int:
    """Control steps each policy action is held for: control_hz / fps, a whole number.

    Raises:
      ValueError: unknown fps, or a rate that does not divide the control rate.
    """
    if fps is None:
        raise ValueError(
            "the skill's frame rate is unknown (a checkpoint / artifact from before it was "
            "recorded): pass the rate its demonstrations were recorded at"
        )
    if not (fps > 0 and control_hz > 0):
        raise ValueError(f"rates must be > 0, got fps={fps}, control_hz={control_hz}")
    k = control_hz / fps
    if k < 1 or abs(k - round(k)) > 1e-6:
        raise ValueError(
            f"the skill acts at {fps:g} Hz, which does not divide the {control_hz:g} Hz control rate"
        )
    return int(round(k))


def qpos_from_state(state: RobotState) -> np.ndarray:
    """(envs.robot.RECORDED_QPOS,) the recorded-qpos layout of a driver's measurement (root
    position from the estimator, zero without one; both fingers at the one reported opening), so
    a `skills.act.policy.SkillObservation` can be made from a `RobotState`."""
    joints = np.asarray(state.joint_pos, np.float64)
    if joints.shape != (len(robot.LEG_JOINTS) + len(robot.ARM_JOINTS),):
        raise ValueError(f"RobotState.joint_pos has shape {joints.shape}, expected (18,)")
    pos = np.zeros(3) if state.base_pos is None else np.asarray(state.base_pos, np.float64)
    grip = [float(state.gripper_pos)] * len(robot.FINGER_JOINTS)
    return np.concatenate([pos, np.asarray(state.base_quat, np.float64), joints, grip])


# The proprio kinds a RobotState gives (`skills.data.proprio`), with their widths.
STATE_PROPRIO = {"robot": robot.PROPRIO_SIZE, "robot_hand": robot.PROPRIO_SIZE + robot.HAND_SIZE}


def proprio_from_state(state: RobotState, kind: str = "robot") -> np.ndarray:
    """(STATE_PROPRIO[kind],) float32 proprio of a driver's measurement: the same
    `envs.robot.proprio_from_qpos` the policy was trained on (it ignores the root position),
    and for "robot_hand" the hand's position from the arm's forward kinematics
    (`envs.robot.hand_position`)."""
    if kind not in STATE_PROPRIO:
        raise ValueError(f"proprio kind must be one of {sorted(STATE_PROPRIO)}, got {kind!r}")
    qpos = qpos_from_state(state)
    parts = [robot.proprio_from_qpos(qpos)]
    if kind == "robot_hand":
        parts.append(robot.hand_position(qpos))
    return np.concatenate(parts).astype(np.float32)


def read_skill_info(artifact: Artifact) -> dict:
    """The artifact's `SKILL_FILE` ({"proprio", "fps", ...}), or the defaults without one."""
    info = {"proprio": "qpos", "fps": None}
    if SKILL_FILE not in artifact.manifest.files:
        return info
    where = str(artifact.directory / SKILL_FILE)
    try:
        info.update(json.loads((artifact.directory / SKILL_FILE).read_text()))
    except (OSError, ValueError) as e:
        raise ArtifactError(where, "(file)", f"cannot read: {e}") from e
    kinds = ("qpos", *STATE_PROPRIO)
    if info["proprio"] not in kinds:
        raise ArtifactError(where, "proprio", f"must be one of {kinds}, got {info['proprio']!r}")
    fps = info["fps"]
    if fps is not None and not (isinstance(fps, int | float) and fps > 0):
        raise ArtifactError(where, "fps", f"must be a positive rate or null, got {fps!r}")
    return info


class ChunkExecutor:
    """One action per control step from chunks, and when to stop (see the module docstring)."""

    def __init__(self, spec: ChunkSpec):
        self.spec = spec
        self.detector = EndDetector(tau=spec.end_threshold, window=spec.end_consecutive)
        self.ensembler = (
            None
            if spec.ensemble_coeff is None
            else TemporalEnsembler(spec.ensemble_coeff, spec.chunk_size)
        )
        self.reset()

    def reset(self) -> None:
        self.detector.reset()
        if self.ensembler is not None:
            self.ensembler.reset()
        self._pending: list[tuple[np.ndarray, float]] = []

    def step(self, predict: Callable[[], Chunk]) -> tuple[np.ndarray, float, bool]:
        """(action (A,), end probability, stop); `predict()` is called only when a chunk is due."""
        if self.ensembler is not None:
            actions, ends = predict()
            action, _ = self.ensembler.update(actions)
            end = float(np.asarray(ends)[0])  # the newest prediction (module docstring)
        else:
            if not self._pending:
                actions, ends = predict()
                n = self.spec.action_steps
                self._pending = list(zip(actions[:n], np.asarray(ends[:n]).tolist(), strict=True))
            action, end = self._pending.pop(0)
        return action, float(end), self.detector.update(end)


class ArtifactSkill:
    """A loaded skill artifact with its task text, stepped once per control tick.

    Args:
      artifact: `runtime.load(DIR)` of a skill artifact (kind "skill").
      texts: the task text(s) (the planner's object words); the first N are used, the last one
        repeated if fewer, as at training.
    """

    def __init__(self, artifact: Artifact, texts: Sequence[str] | str = ()):
        m = artifact.manifest
        where = str(artifact.directory / "manifest.json")
        if m.chunking is None or not m.cameras:
            raise ArtifactError(where, "chunking", "a skill artifact needs chunking and cameras")
        if m.entry != CHUNK_FN:
            raise ArtifactError(where, "entry", f"a skill artifact's entry is {CHUNK_FN!r}")
        self.artifact, self.fn = artifact, artifact.functions[CHUNK_FN]
        self.cameras = m.cameras
        specs = {t.name: t for t in self.fn.spec.inputs}
        # A policy without the image-text map (the ablation) has no `text_emb` input.
        self.uses_text = TEXT_EMB in specs
        want = {IMAGE_PREFIX + c.name for c in m.cameras} | {PROPRIO} | (specs.keys() & {TEXT_EMB})
        if set(specs) != want:
            raise ArtifactError(where, f"functions.{CHUNK_FN}.inputs", f"expected {sorted(want)}")
        text_shape = specs[TEXT_EMB].shape[1:] if self.uses_text else (0, 0)
        self.n_texts, self.text_dim = (int(d) for d in text_shape)
        self.executor = ChunkExecutor(m.chunking)
        info = read_skill_info(artifact)
        self.proprio_kind: str = info["proprio"]
        self.fps: float | None = None if info["fps"] is None else float(info["fps"])
        self.proprio_dim = int(specs[PROPRIO].shape[1])
        width = STATE_PROPRIO.get(self.proprio_kind)
        if width is not None and self.proprio_dim != width:
            raise ArtifactError(
                where, f"functions.{CHUNK_FN}.inputs.{PROPRIO}",
                f"proprio {self.proprio_kind!r} is {width} wide, the input is {self.proprio_dim}",
            )  # fmt: skip
        self._text_emb: np.ndarray | None = None
        self._tokenizer: ClipTokenizer | None = None
        if texts and self.uses_text:
            self.set_texts(texts)

    def text_embeddings(self, texts: Sequence[str]) -> np.ndarray:
        """(N, D) embeddings of `texts` through the artifact's tokenizer and text tower."""
        if TEXT_FN not in self.artifact.functions:
            raise ArtifactError(str(self.artifact.directory), "functions", "no text function")
        text_fn = self.artifact.functions[TEXT_FN]
        if self._tokenizer is None:
            if VOCAB_FILE not in self.artifact.manifest.files:
                raise ArtifactError(str(self.artifact.directory), f"files.{VOCAB_FILE}", "missing")
            (tokens,) = text_fn.spec.inputs
            self._tokenizer = ClipTokenizer(
                self.artifact.directory / VOCAB_FILE, context_length=int(tokens.shape[1])
            )
        return text_fn({TOKENS: self._tokenizer(list(texts))})[TEXT_EMB]

    def set_texts(self, texts: Sequence[str] | str) -> None:
        texts = [texts] if isinstance(texts, str) else list(texts)
        if not texts:
            raise ValueError("a skill needs at least one task text")
        texts = texts[: self.n_texts]
        texts += [texts[-1]] * (self.n_texts - len(texts))
        self._text_emb = self.text_embeddings(texts)[None].astype(np.float32)
        self.reset()

    def set_text_embeddings(self, text_emb: np.ndarray) -> None:
        """Use precomputed (N, D) embeddings (e.g. cached per object word) instead of texts."""
        emb = np.asarray(text_emb, np.float32)
        if emb.shape != (self.n_texts, self.text_dim):
            raise ValueError(f"text_emb must be ({self.n_texts}, {self.text_dim}), got {emb.shape}")
        self._text_emb = emb[None]
        self.reset()

    def reset(self) -> None:
        self.executor.reset()

    def hold_steps(self, control_hz: float) -> int:
        """Control steps each action is held for (`hold_steps(self.fps, control_hz)`)."""
        return hold_steps(self.fps, control_hz)

    def proprio(self, state: RobotState) -> np.ndarray:
        """The `proprio` input of a driver's measurement (`proprio_from_state`)."""
        if self.proprio_kind not in STATE_PROPRIO:
            raise ValueError(
                f"{self.artifact.directory}: this skill takes a raw 'qpos' proprio of another "
                "robot, which a RobotState does not give; pass the vector to `step` yourself"
            )
        return proprio_from_state(state, self.proprio_kind)

    def predict(self, images: Mapping[str, np.ndarray], proprio: np.ndarray) -> Chunk:
        """One chunk: actions (k, A) and end probabilities (k,) from uint8 camera images."""
        if self.uses_text and self._text_emb is None:
            raise RuntimeError("set the task text first (set_texts / set_text_embeddings)")
        missing = [c.name for c in self.cameras if c.name not in images]
        if missing:
            raise ValueError(f"observation lacks camera(s) {missing}; has {sorted(images)}")
        inputs = {IMAGE_PREFIX + c.name: camera_input(images[c.name], c) for c in self.cameras}
        inputs[PROPRIO] = np.asarray(proprio, np.float32)[None]
        if self.uses_text:
            inputs[TEXT_EMB] = self._text_emb
        out = self.fn(inputs)
        return out[ACTIONS][0], out[END_PROB][0]

    def step(
        self, images: Mapping[str, np.ndarray], proprio: np.ndarray
    ) -> tuple[np.ndarray, float, bool]:
        """(action (A,), end probability, stop) for this policy step (one frame period; see
        `hold_steps`). `proprio`: (S,), e.g. `self.proprio(robot_state)`."""
        return self.executor.step(lambda: self.predict(images, proprio))
