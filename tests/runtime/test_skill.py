"""runtime.skill over a hand-made skill artifact: the end rule per prediction, chunk execution,
temporal ensembling, the text path through the artifact's tokenizer file, and input errors.

The artifact's `chunk` function is a tiny exported function whose end probability is the first
proprio entry plus a per-step ramp, so each test scripts the end probabilities it feeds the rule.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax import export

from runtime.artifact import ArtifactFields, load, write_artifact
from runtime.manifest import ArtifactError, CameraSpec, ChunkSpec
from runtime.skill import SKILL_FILE, ArtifactSkill, ChunkExecutor, hold_steps
from runtime.tokenizer import VOCAB_FILE

MERGES = Path(__file__).resolve().parents[2] / "skills/encoders/assets/bpe_simple_vocab_16e6.txt.gz"
K, A, D = 4, 2, 3
CAMERAS = (
    CameraSpec("head", 4, 6, mean=(0.5,) * 3, std=(0.25,) * 3),
    CameraSpec("wrist", 2, 2, mean=(0.0,) * 3, std=(1.0,) * 3),
)


def chunk(params, inputs):
    """actions[i] = step i + proprio[1] + image means + text sum; end[i] = proprio[0] + ramp * i."""
    p = inputs["proprio"]
    img = inputs["image/head"].mean((1, 2, 3)) + inputs["image/wrist"].mean((1, 2, 3))
    base = p[:, 1] + img + inputs["text_emb"].sum((1, 2)) * params["text_gain"]
    steps = jnp.arange(K, dtype=jnp.float32)
    actions = (base[:, None] + steps)[:, :, None] * jnp.ones(A)
    end = p[:, :1] + params["ramp"] * steps
    return {"actions": actions, "end_prob": end}


def text(params, inputs):
    """The first three token ids after SOT, scaled: the embedding shows which ids came in."""
    return {"text_emb": inputs["tokens"][:, 1:4].astype(jnp.float32) * params["scale"]}


def _artifact(d: Path, chunking: ChunkSpec, ramp: float = 0.0, skill: str | None = None) -> Path:
    """The scripted artifact; `skill`: the text of its skill.json (none without)."""
    (b,) = export.symbolic_shape("B")
    s = jax.ShapeDtypeStruct
    # (1,)-shaped, not scalars: safetensors stores a 0-d array as (1,)
    w_chunk = {"ramp": np.full(1, ramp, np.float32), "text_gain": np.ones(1, np.float32)}
    w_text = {"scale": np.full(1, 1e-3, np.float32)}
    inputs = {
        "image/head": s((b, 4, 6, 3), jnp.float32),
        "image/wrist": s((b, 2, 2, 3), jnp.float32),
        "proprio": s((b, 2), jnp.float32),
        "text_emb": s((b, 1, D), jnp.float32),
    }
    specs = lambda w: {k: s(np.shape(v), np.float32) for k, v in w.items()}  # noqa: E731
    exported = {
        "chunk": export.export(jax.jit(chunk), platforms=("cpu", "cuda"))(specs(w_chunk), inputs),
        "text": export.export(jax.jit(text), platforms=("cpu", "cuda"))(
            specs(w_text), {"tokens": s((b, 77), jnp.int32)}
        ),
    }
    rng = np.random.default_rng(0)
    g_chunk = {k: rng.uniform(size=(2, *v.shape[1:])).astype(np.float32) for k, v in inputs.items()}
    g_text = {"tokens": rng.integers(0, 49408, size=(2, 77)).astype(np.int32)}
    golden = {
        "chunk": (g_chunk, {k: np.asarray(v) for k, v in chunk(w_chunk, g_chunk).items()}),
        "text": (g_text, {k: np.asarray(v) for k, v in text(w_text, g_text).items()}),
    }
    d.mkdir(parents=True)
    shutil.copyfile(MERGES, d / VOCAB_FILE)
    extra = (VOCAB_FILE,)
    if skill is not None:
        (d / SKILL_FILE).write_text(skill)
        extra += (SKILL_FILE,)
    fields = ArtifactFields(
        kind="skill",
        name="scripted",
        git_commit="0" * 40,
        config_hash="c" * 64,
        entry="chunk",
        cameras=CAMERAS,
        chunking=chunking,
        extra_files=extra,
    )
    write_artifact(d, exported, {"chunk": w_chunk, "text": w_text}, fields, golden)
    return d


def _spec(action_steps=1, coeff=None, window=10, tau=0.8):
    return ChunkSpec(K, action_steps, coeff, end_threshold=tau, end_consecutive=window)


def _images(level=0):
    return {c.name: np.full((c.height, c.width, 3), level, np.uint8) for c in CAMERAS}


@pytest.fixture(scope="module")
def per_step(tmp_path_factory):
    """Queried every step, no ensembling: each step's end probability is one new prediction."""
    return load(_artifact(tmp_path_factory.mktemp("a") / "per_step", _spec()))


def test_end_rule_per_prediction_nine_highs_go_on_ten_stop(per_step):
    skill = ArtifactSkill(per_step, "soda can")
    script = [0.9] * 9 + [0.5] + [0.9] * 9 + [0.81]  # a low resets; the 10th high in a row stops
    stops = [skill.step(_images(), np.array([p, 0.0]))[2] for p in script]
    assert stops == [False] * 19 + [True]
    skill.reset()
    stops = [skill.step(_images(), np.array([0.79, 0.0]))[2] for _ in range(12)]
    assert not any(stops)  # below tau never stops, however long


def test_chunks_execute_in_order_and_query_every_action_steps(tmp_path):
    art = load(_artifact(tmp_path / "a", _spec(action_steps=3, window=4), ramp=0.1))
    skill = ArtifactSkill(art, "x")
    calls = []
    predict = skill.predict
    skill.predict = lambda *a: calls.append(a[1][1]) or predict(*a)  # type: ignore[method-assign]
    got = [skill.step(_images(), np.array([0.65, 10.0 * t])) for t in range(7)]
    assert calls == [0.0, 30.0, 60.0]  # a chunk at steps 0, 3 and 6
    offset = got[0][0][0]  # image means and text embedding, the same every step here
    np.testing.assert_allclose(
        [a[0] - offset for a, _, _ in got], [0, 1, 2, 30, 31, 32, 60], atol=1e-4
    )
    # executed end probs 0.65 .75 .85 | .65 .75 .85 | .65: never 4 highs in a row
    np.testing.assert_allclose([e for _, e, _ in got], [0.65, 0.75, 0.85] * 2 + [0.65], atol=1e-6)
    assert not any(s for _, _, s in got)


def test_temporal_ensembling_averages_overlapping_chunks(tmp_path):
    art = load(_artifact(tmp_path / "a", _spec(coeff=0.0, window=2), ramp=0.0))
    skill = ArtifactSkill(art, "x")
    a0, e0, s0 = skill.step(_images(), np.array([0.9, 0.0]))
    a1, e1, s1 = skill.step(_images(), np.array([0.6, 10.0]))
    offset = a0[0]
    # step 1: chunk 0's step 1 (1) and chunk 1's step 0 (10), equal weights
    np.testing.assert_allclose(a1 - offset, [5.5, 5.5], atol=1e-4)
    # the end rule reads the newest prediction (0.6 resets), not the ensembled 0.75
    assert e1 == pytest.approx(0.6) and (s0, s1) == (False, False)


def test_text_goes_through_the_artifacts_tokenizer_and_tower(per_step):
    skill = ArtifactSkill(per_step, "a photo of a cat.")
    np.testing.assert_allclose(skill._text_emb[0, 0], np.array([320, 1125, 539]) * 1e-3, rtol=1e-6)
    emb = skill.text_embeddings(["soda can", "trash bin"])
    assert emb.shape == (2, D) and not np.allclose(emb[0], emb[1])
    a_cat = skill.predict(_images(), np.zeros(2))[0]
    skill.set_texts(["soda can", "ignored: n_texts is 1"])
    a_can = skill.predict(_images(), np.zeros(2))[0]
    np.testing.assert_allclose(a_can - a_cat, emb[0].sum() - 1.984, atol=1e-4)
    skill.set_text_embeddings(np.zeros((1, D)))
    with pytest.raises(ValueError, match=r"text_emb must be \(1, 3\)"):
        skill.set_text_embeddings(np.zeros((2, D)))


def test_camera_normalisation_and_input_errors(per_step):
    skill = ArtifactSkill(per_step, "x")
    dark, bright = (skill.predict(_images(v), np.zeros(2))[0][0, 0] for v in (0, 255))
    # head: (0 - .5) / .25 = -2 -> (1 - .5) / .25 = 2; wrist: 0 -> 1: the mean rises by 5
    assert bright - dark == pytest.approx(5.0, abs=1e-4)
    with pytest.raises(ValueError, match="lacks camera"):
        skill.predict({"head": _images()["head"]}, np.zeros(2))
    with pytest.raises(ValueError, match="camera head: expected uint8"):
        skill.predict({**_images(), "head": np.zeros((8, 8, 3), np.uint8)}, np.zeros(2))
    with pytest.raises(RuntimeError, match="task text"):
        ArtifactSkill(per_step).predict(_images(), np.zeros(2))


def test_refuses_a_non_skill_artifact(tmp_path, per_step):
    import dataclasses

    art = dataclasses.replace(
        per_step, manifest=dataclasses.replace(per_step.manifest, chunking=None)
    )
    with pytest.raises(ArtifactError, match="chunking"):
        ArtifactSkill(art)


def test_executor_without_an_artifact():
    ex = ChunkExecutor(_spec(action_steps=2, window=3))
    chunks = iter([(np.arange(K)[:, None] * np.ones(A), np.full(K, 0.9))] * 3)
    got = [ex.step(lambda: next(chunks)) for _ in range(4)]
    assert [s for _, _, s in got] == [False, False, True, True]
    assert [a[0] for a, _, _ in got] == [0, 1, 0, 1]


def test_proprio_from_a_drivers_state_is_the_training_proprio():
    """The sim driver's RobotState gives the vector `envs.robot.proprio_from_qpos` gives on the
    recorded qpos (IMU quaternion sensor = root orientation; reported opening = left finger)."""
    import mujoco

    from envs import robot
    from runtime.drivers.sim import MujocoDriver
    from runtime.skill import proprio_from_state, qpos_from_state

    drv = MujocoDriver()
    m, d = drv.model, drv.data
    idx = robot.RobotIndex.from_model(m)
    d.qpos[idx.root_qpos : idx.root_qpos + 7] = (1.5, -2.0, 0.5, 0.98, 0.1, -0.1, 0.14)
    d.qpos[idx.root_qpos + 3 : idx.root_qpos + 7] /= np.linalg.norm(d.qpos[3:7])
    d.qpos[idx.arm_qpos] += 0.2
    d.qpos[idx.finger_qpos] = 0.03
    mujoco.mj_forward(m, d)
    state = drv.observe()
    r = idx.root_qpos
    recorded = np.concatenate([d.qpos[r : r + 7], d.qpos[idx.leg_qpos], d.qpos[idx.arm_qpos],
                               d.qpos[idx.finger_qpos]])  # fmt: skip
    np.testing.assert_allclose(qpos_from_state(state), recorded, atol=1e-6)
    np.testing.assert_allclose(
        proprio_from_state(state), robot.proprio_from_qpos(recorded), atol=1e-6
    )
    assert proprio_from_state(state).shape == (robot.PROPRIO_SIZE,)
    # "robot_hand": the hand's position from the arm's kinematics, where the sim puts the EE
    # site (relative to the trunk, in its yaw frame).
    hand = proprio_from_state(state, "robot_hand")[robot.PROPRIO_SIZE :]
    rel = d.site_xpos[m.site(robot.EE_SITE).id] - d.xpos[idx.trunk_body]
    w, x, y, z = d.qpos[r + 3 : r + 7]
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    c, s = np.cos(yaw), np.sin(yaw)
    np.testing.assert_allclose(hand, (c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]),
                               atol=1e-5)  # fmt: skip
    with pytest.raises(ValueError, match="proprio kind must be one of"):
        proprio_from_state(state, "privileged")


def test_skill_file_sets_the_proprio_kind_and_rate(tmp_path):
    import json

    skill = ArtifactSkill(load(_artifact(tmp_path / "a", _spec())), "x")
    assert (skill.proprio_kind, skill.fps) == ("qpos", None)  # no skill.json: raw, rate unknown
    with pytest.raises(ValueError, match="frame rate is unknown"):
        skill.hold_steps(50.0)
    with pytest.raises(ValueError, match="raw 'qpos' proprio"):
        skill.proprio(None)
    info = json.dumps({"proprio": "qpos", "fps": 25.0})
    skill = ArtifactSkill(load(_artifact(tmp_path / "b", _spec(), skill=info)), "x")
    assert (skill.fps, skill.hold_steps(50.0), hold_steps(25.0, 50.0)) == (25.0, 2, 2)
    with pytest.raises(ValueError, match="does not divide"):
        skill.hold_steps(60.0)
    robot_info = json.dumps({"proprio": "robot", "fps": 25.0})
    art = load(_artifact(tmp_path / "c", _spec(), skill=robot_info))
    with pytest.raises(ArtifactError, match="proprio 'robot' is 22 wide, the input is 2"):
        ArtifactSkill(art, "x")
    hand_info = json.dumps({"proprio": "robot_hand", "fps": 25.0})
    art = load(_artifact(tmp_path / "h", _spec(), skill=hand_info))
    with pytest.raises(ArtifactError, match="proprio 'robot_hand' is 25 wide, the input is 2"):
        ArtifactSkill(art, "x")
    art = load(_artifact(tmp_path / "d", _spec(), skill=json.dumps({"proprio": "joints"})))
    with pytest.raises(
        ArtifactError, match=r"skill.json: proprio: must be one of \('qpos', 'robot'"
    ):
        ArtifactSkill(art, "x")
