"""Artifact round trip (export -> write -> load -> call) and every bad-artifact case."""

import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax import export

import runtime
from runtime import robot_io
from runtime.artifact import ArtifactFields, config_hash, load, write_artifact
from runtime.manifest import MANIFEST_FILE, ArtifactError, CameraSpec, ChunkSpec

CONFIG = {"ppo": {"lr": 3e-4, "epochs": 5}, "task": {"ctrl_dt": 0.02}}
CAMERA = CameraSpec(
    "head_cam", height=224, width=224, mean=(0.48, 0.46, 0.41), std=(0.27, 0.26, 0.28)
)


def mlp(params, inputs):
    """2-layer MLP with a recurrent carry, weights as arguments (the exporter ABI)."""
    h = jnp.tanh(inputs["obs"] @ params["w1"] + params["b1"])
    y = h @ params["w2"] + params["b2"]
    return {"action": y, "carry/h": 0.5 * inputs["carry/h"] + h}


def _weights(key):
    k1, k2 = jax.random.split(key)
    return {
        "w1": np.asarray(jax.random.normal(k1, (5, 8)), np.float32),
        "b1": np.zeros(8, np.float32),
        "w2": np.asarray(jax.random.normal(k2, (8, 3)), np.float32),
        "b2": np.full(3, 0.1, np.float32),
    }


def _export(platforms=("cpu", "cuda")):
    (b,) = export.symbolic_shape("B")
    params = {
        k: jax.ShapeDtypeStruct(v.shape, v.dtype) for k, v in _weights(jax.random.key(0)).items()
    }
    inputs = {
        "obs": jax.ShapeDtypeStruct((b, 5), jnp.float32),
        "carry/h": jax.ShapeDtypeStruct((b, 8), jnp.float32),
    }
    return export.export(jax.jit(mlp), platforms=platforms)(params, inputs)


def _golden(weights, n=4):
    rng = np.random.default_rng(0)
    g_in = {
        "obs": rng.normal(size=(n, 5)).astype(np.float32),
        "carry/h": np.zeros((n, 8), np.float32),
    }
    g_out = {k: np.asarray(v) for k, v in mlp(weights, g_in).items()}
    return g_in, g_out


def _fields(**kw):
    n = len(robot_io.POLICY_JOINTS)
    base = dict(
        kind="test",
        name="mlp",
        git_commit="0" * 40,
        config_hash="c" * 64,
        entry="step",
        robot=robot_io.robot_spec((300.0,) * 12 + (400.0,) * 6, (6.0,) * 12 + (40.0,) * 6, 0.02),
        safety=robot_io.safety_spec(max_target_step=0.04, max_tilt=1.0, min_base_height=0.2),
        chunking=ChunkSpec(
            chunk_size=20,
            action_steps=10,
            ensemble_coeff=None,
            end_threshold=0.9,
            end_consecutive=3,
        ),
    )
    assert len(base["robot"].kp) == n
    base.update(kw)
    return ArtifactFields(**base)


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("art") / "good"
    d.mkdir()
    (d / "vocab.txt").write_text("box\nbin\nshelf\n")  # an extra file the manifest must hash
    w = _weights(jax.random.key(0))
    fields = _fields(extra_files=("vocab.txt",), cameras=(CAMERA,), config_hash=config_hash(CONFIG))
    write_artifact(d, {"step": _export()}, {"step": w}, fields, {"step": _golden(w)})
    return d


@pytest.fixture
def copy(good, tmp_path):
    d = tmp_path / "a"
    shutil.copytree(good, d)
    return d


def _edit_manifest(d, edit):
    m = json.loads((d / MANIFEST_FILE).read_text())
    edit(m)
    (d / MANIFEST_FILE).write_text(json.dumps(m))


def _raises(d, file_part, field_part, **kw):
    with pytest.raises(ArtifactError) as e:
        load(d, **kw)
    assert file_part in e.value.file and field_part in e.value.field, str(e.value)
    return e.value


def test_round_trip_matches_the_jax_function(good):
    art = runtime.load(good)
    w = _weights(jax.random.key(0))
    for batch in (1, 7):  # the symbolic batch dim takes any size
        x = {
            "obs": np.random.default_rng(batch).normal(size=(batch, 5)).astype(np.float32),
            "carry/h": np.ones((batch, 8), np.float32),
        }
        got = art(x)
        want = mlp(w, x)
        for k in want:
            np.testing.assert_allclose(got[k], np.asarray(want[k]), atol=1e-6)
    m = art.manifest
    assert m.build.platforms == ("cpu", "cuda") and m.build.jax_version == jax.__version__
    assert {t.name: t.shape for t in m.functions["step"].inputs} == {
        "obs": ("B", 5),
        "carry/h": ("B", 8),
    }
    r = m.robot
    sdk = np.array(r.policy_joints)[list(r.policy_to_sdk)]
    assert (
        tuple(sdk) == robot_io.SDK_JOINTS
        and r.sdk_motors[0] == "FR_0"
        and r.sdk_motors[12] == "joint1"
    )
    assert set(m.files) == {"step.jax", "step.safetensors", "step.golden.npz", "vocab.txt"}
    assert m.cameras == (CAMERA,) and m.chunking.chunk_size == 20
    assert m.build.config_hash == config_hash(
        {"task": {"ctrl_dt": 0.02}, "ppo": {"epochs": 5, "lr": 3e-4}}
    )


def test_call_rejects_a_wrong_input_shape(good):
    art = runtime.load(good)
    with pytest.raises(ArtifactError, match="inputs.obs"):
        art({"obs": np.zeros((2, 6), np.float32), "carry/h": np.zeros((2, 8), np.float32)})
    with pytest.raises(ArtifactError, match=r"inputs\.(obs|carry/h)"):  # B can't be 2 and 3
        art({"obs": np.zeros((2, 5), np.float32), "carry/h": np.zeros((3, 8), np.float32)})
    with pytest.raises(ArtifactError, match="inputs"):
        art({"obs": np.zeros((2, 5), np.float32)})


@pytest.mark.parametrize(
    "name", [MANIFEST_FILE, "step.jax", "step.safetensors", "step.golden.npz", "vocab.txt"]
)
def test_missing_file(copy, name):
    (copy / name).unlink()
    _raises(copy, name, "" if name == MANIFEST_FILE else f"files.{name}")


@pytest.mark.parametrize("name", ["step.jax", "step.safetensors", "step.golden.npz", "vocab.txt"])
def test_sha_mismatch(copy, name):
    with open(copy / name, "ab") as f:
        f.write(b"\0")
    err = _raises(copy, name, f"files.{name}")
    assert "sha256" in str(err)


def test_unknown_schema(copy):
    _edit_manifest(copy, lambda m: m.update(schema_version=99))
    _raises(copy, MANIFEST_FILE, "schema_version")


def test_schema_1_asks_for_a_re_export(copy):
    def edit(m):
        m.update(schema_version=1)
        m.pop("safety")

    _edit_manifest(copy, edit)
    assert "re-export" in str(_raises(copy, MANIFEST_FILE, "schema_version"))


def test_safety_section_round_trips(good):
    from runtime.safety import SafetyConfig

    m = runtime.load(good).manifest
    assert m.safety == _fields().safety
    cfg = SafetyConfig.from_manifest(m)
    assert (cfg.max_target_step, cfg.max_tilt, cfg.min_base_height) == (0.04, 1.0, 0.2)
    np.testing.assert_allclose(cfg.dq_max, m.safety.dq_max)


def test_zero_dimensional_weights_round_trip(tmp_path):
    """A scalar weight (shape ()) is stored as shape () and reloads as a scalar argument."""

    def scaled(params, inputs):
        return {"y": params["scale"] * inputs["x"] + params["bias"][0]}

    w = {"scale": np.array(2.5, np.float32), "bias": np.array([0.5], np.float32)}
    (b,) = export.symbolic_shape("B")
    p_specs = {k: jax.ShapeDtypeStruct(v.shape, v.dtype) for k, v in w.items()}
    exp = export.export(jax.jit(scaled), platforms=("cpu",))(
        p_specs, {"x": jax.ShapeDtypeStruct((b, 3), jnp.float32)}
    )
    x = np.arange(6, dtype=np.float32).reshape(2, 3)
    golden = {"step": ({"x": x}, {"y": 2.5 * x + 0.5})}
    d = tmp_path / "scalar"
    m = write_artifact(d, {"step": exp}, {"step": w}, _fields(), golden)
    assert {t.name: t.shape for t in m.functions["step"].params} == {"scale": (), "bias": (1,)}
    art = load(d, platform="cpu")
    from safetensors.numpy import load_file

    assert load_file(str(d / "step.safetensors"))["scale"].shape == ()
    np.testing.assert_allclose(art({"x": x[:1]})["y"], 2.5 * x[:1] + 0.5)


def test_platform_not_exported(copy):
    _raises(copy, MANIFEST_FILE, "build.platforms", platform="rocm")


def test_blob_exported_for_another_platform(tmp_path):
    w = _weights(jax.random.key(0))
    d = tmp_path / "cuda_only"
    write_artifact(d, {"step": _export(("cuda",))}, {"step": w}, _fields(), {"step": _golden(w)})
    _raises(d, MANIFEST_FILE, "build.platforms")  # this machine runs cpu
    _edit_manifest(d, lambda m: m["build"].update(platforms=["cpu"]))  # a lying manifest
    _raises(d, "step.jax", "build.platforms")


def test_shape_mismatch_manifest_vs_blob(copy):
    def edit(m):
        for t in m["functions"]["step"]["inputs"]:
            if t["name"] == "obs":
                t["shape"] = ["B", 6]

    _edit_manifest(copy, edit)
    _raises(copy, MANIFEST_FILE, "functions.step.inputs.obs")


def test_shape_mismatch_weights_vs_blob(copy):
    from safetensors.numpy import save_file

    from runtime.artifact import sha256

    w = _weights(jax.random.key(0))
    w["w1"] = np.zeros((5, 9), np.float32)
    save_file(w, str(copy / "step.safetensors"))  # re-hash: a consistent but wrong artifact
    _edit_manifest(
        copy, lambda m: m["files"].update({"step.safetensors": sha256(copy / "step.safetensors")})
    )
    _raises(copy, "step.safetensors", "w1")


def test_jax_version_out_of_window(copy):
    _edit_manifest(copy, lambda m: m["build"].update(jax_window=["0.1.0", "0.2.0"]))
    err = _raises(copy, MANIFEST_FILE, "build.jax_window")
    assert jax.__version__ in str(err)


def test_calling_convention_out_of_range(copy):
    _edit_manifest(copy, lambda m: m["build"].update(calling_convention_version=1))
    _raises(copy, MANIFEST_FILE, "build.calling_convention_version")


def test_golden_mismatch(copy):
    from runtime.artifact import sha256

    gold = dict(np.load(copy / "step.golden.npz"))
    gold["out/action"] = gold["out/action"] + 1e-3
    np.savez(copy / "step.golden.npz", **gold)
    _edit_manifest(
        copy, lambda m: m["files"].update({"step.golden.npz": sha256(copy / "step.golden.npz")})
    )
    _raises(copy, "step.golden.npz", "out/action")


def test_writer_refuses_a_wrong_golden(tmp_path):
    w = _weights(jax.random.key(0))
    g_in, g_out = _golden(w)
    with pytest.raises(ArtifactError, match="out/action"):
        write_artifact(
            tmp_path / "x",
            {"step": _export()},
            {"step": w},
            _fields(),
            {"step": (g_in, {**g_out, "action": g_out["action"] * 2})},
        )


def test_blob_outside_the_abi(copy):
    from runtime.artifact import sha256

    one_arg = export.export(jax.jit(lambda x: {"y": x * 2}), platforms=("cpu", "cuda"))(
        jax.ShapeDtypeStruct((3,), jnp.float32)
    )
    (copy / "step.jax").write_bytes(one_arg.serialize())
    _edit_manifest(copy, lambda m: m["files"].update({"step.jax": sha256(copy / "step.jax")}))
    err = _raises(copy, "step.jax", "<blob>")
    assert "ABI" in str(err)


def test_garbage_blob(copy):
    from runtime.artifact import sha256

    (copy / "step.jax").write_bytes(b"not a flatbuffer")
    _edit_manifest(copy, lambda m: m["files"].update({"step.jax": sha256(copy / "step.jax")}))
    _raises(copy, "step.jax", "<blob>")


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda m: m["robot"].update(control_dt="fast"), "robot.control_dt"),
        (lambda m: m["robot"]["kp"].pop(), "robot.kp"),
        (lambda m: m["robot"].update(policy_to_sdk=list(range(18))[::-1]), "robot.policy_to_sdk"),
        (lambda m: m["robot"]["sdk_joints"].__setitem__(0, "tail"), "robot.sdk_joints"),
        (lambda m: m["build"].pop("git_commit"), "build.git_commit"),
        (lambda m: m.update(entry="nope"), "entry"),
        (lambda m: m.update(colour="red"), "colour"),
        (lambda m: m["chunking"].update(action_steps=50), "chunking.action_steps"),
        (lambda m: m["chunking"].update(ensemble_coeff=0.01), "chunking.ensemble_coeff"),
        (lambda m: m.pop("safety"), "safety"),
        (lambda m: m["safety"].pop("dq_max"), "safety.dq_max"),
        (lambda m: m["safety"].pop("max_target_step"), "safety.max_target_step"),
        (lambda m: m["safety"]["tau_max"].pop(), "safety.tau_max"),
        (lambda m: m["safety"]["tau_max"].__setitem__(3, 1e4), "safety.tau_max[3]"),
        (lambda m: m["safety"]["dq_max"].__setitem__(14, -1.0), "safety.dq_max[14]"),
        (lambda m: m["safety"]["dq_max"].__setitem__(2, float("nan")), "safety.dq_max[2]"),
        (lambda m: m["safety"]["q_max"].__setitem__(1, 9.0), "safety.q_max[1]"),
        (lambda m: m["safety"]["q_min"].__setitem__(12, -9.0), "safety.q_min[12]"),
        (lambda m: m["safety"]["q_min"].__setitem__(0, 0.8), "safety.q_min[0]"),  # above q_max
        (lambda m: m["safety"].update(max_target_step=0.0), "safety.max_target_step"),
        (lambda m: m["safety"].update(max_target_step=float("inf")), "safety.max_target_step"),
        (lambda m: m["safety"].update(max_target_step=[0.04] * 17), "safety.max_target_step"),
        (
            lambda m: m["safety"].update(max_target_step=[0.2] * 17 + [0.0]),
            "safety.max_target_step[17]",
        ),
        (lambda m: m["safety"].update(max_target_step="fast"), "safety.max_target_step"),
        (lambda m: m["safety"].update(max_tilt=2.0), "safety.max_tilt"),
        (lambda m: m["safety"].update(min_base_height=-0.1), "safety.min_base_height"),
        (lambda m: m["safety"].update(min_base_height="low"), "safety.min_base_height"),
        (
            lambda m: m["functions"]["step"]["inputs"][0].update(shape=["B", 1.5]),
            "functions.step.inputs[0].shape[1]",
        ),
    ],
)
def test_bad_field_is_named(copy, edit, field):
    _edit_manifest(copy, edit)
    _raises(copy, MANIFEST_FILE, field)
