"""Session setup shared by every test process.

One JAX persistent compilation cache per test session, in a fresh temporary folder that the
pytest-xdist workers and the notebook's kernel inherit through the environment: many tests build
the same smoke-sized env and PPO step, and XLA compiling the same program again in another test,
file or worker is most of what the 2-core CI machine spends. A cache hit skips only XLA's
compilation of an identical program (JAX still traces every function), so every test runs the
code path it would without the cache. A folder the caller names in JAX_COMPILATION_CACHE_DIR is
used as is (and kept).
"""

import os
import shutil
import sys
import tempfile

_OWNED = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _OWNED = tempfile.mkdtemp(prefix="wildlma-jax-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _OWNED
    # Programs that take XLA under half a second to compile are not worth the disk round trip.
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")


def pytest_configure(config):
    if "jax" in sys.modules:  # imported before this file (a plugin): set what the env var would
        import jax

        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])


def pytest_unconfigure(config):
    if _OWNED is not None and not hasattr(config, "workerinput"):  # the process that made it
        shutil.rmtree(_OWNED, ignore_errors=True)


def _smoke_skill_run(root):
    """A skill run folder as train_skill.py leaves it (config.json naming the data, a checkpoint),
    with random-init params: export and deploy plumbing are under test, not training."""
    import json

    import jax
    import pytest

    from skills.act.arrays import data_spec
    from skills.act.backbone import load_backbone
    from skills.act.checkpoint import CheckpointWriter, make_meta
    from skills.act.config import ACTConfig
    from skills.act.model import init_act, make_act
    from skills.data.episodes import read_episode
    from skills.data.normalize import dataset_norm_stats
    from skills.data.synthetic import write_synthetic_dataset
    from skills.encoders import EncoderConfig

    paths = write_synthetic_dataset(root / "data", n_episodes=2, length=12)
    episodes = [read_episode(p) for p in paths]
    backbone = load_backbone(EncoderConfig.smoke("clip"))
    act = ACTConfig.smoke(chunk_size=4, n_action_steps=2)
    spec = data_spec(
        episodes,
        feature_dim=backbone.encoder.feature_dim,
        grid=backbone.encoder.grid,
        text_dim=backbone.text_encoder.embed_dim,
    )
    if spec.proprio != "robot":
        pytest.fail(f"synthetic episodes should have the robot's qpos layout, got {spec.proprio}")
    params = init_act(make_act(act, spec), jax.random.key(0))
    run = root / "run"
    stats = dataset_norm_stats(episodes, proprio=spec.proprio)
    meta = make_meta(act, spec, backbone.encoder_json(), backbone.info(), stats, fps=25.0)
    writer = CheckpointWriter(run / "checkpoints", meta)
    writer.save(5, params, {})
    writer.close()
    (run / "config.json").write_text(json.dumps({"data": str(root / "data")}))
    return run, episodes


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def smoke_skill_run():
    """`smoke_skill_run(folder) -> (run folder, episodes)`: a random-init smoke skill checkpoint."""
    return _smoke_skill_run
