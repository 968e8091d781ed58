"""The smoke preset end to end: render, train, save, load through `load_pretrained`, retrieve."""

import dataclasses
from pathlib import Path

import jax
import numpy as np
import pytest

from experiments import train_simclip
from skills.encoders.api import load_pretrained
from skills.encoders.simclip import shards
from skills.encoders.simclip.evaluate import Probe, retrieval
from skills.encoders.simclip.io import WEIGHTS_FILE, encoder_config_of
from skills.encoders.simclip.model import init_params
from skills.encoders.simclip.train import Batch, positives


def _train_retrieval(probe: Probe, d) -> dict[str, float]:
    n = 64
    images = d["images"][:n].astype(np.float32) / 255.0
    chosen = np.zeros(n, np.int32)  # slot 0 is always an object
    batch = Batch(None, None, None, d["name_id"][:n].astype(np.int32), d["color_id"][:n].astype(np.int32),
                  d["named_color"][:n], chosen)  # fmt: skip
    texts = [str(c) for c in d["captions"][:n, 0]]
    return retrieval(probe.pooled(images), probe.text(texts), np.asarray(positives(batch)))


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("simclip")
    cfg = dataclasses.replace(train_simclip.smoke(), runs_dir=tmp / "runs", out=tmp / "ckpt")
    return train_simclip.main(cfg, quiet=True), cfg


def test_smoke_preset_raises_retrieval_above_chance(smoke_run):
    summary, cfg = smoke_run
    enc = encoder_config_of(cfg.out)
    assert (enc.variant, enc.image_size) == ("tiny", 64)
    params = load_pretrained(enc, Path(cfg.out) / WEIGHTS_FILE)
    d = shards.read_corpus(summary["train_dir"])
    trained = _train_retrieval(Probe(enc, params, 32), d)
    random = _train_retrieval(Probe(enc, init_params(jax.random.key(0), enc), 32), d)
    assert trained["i2t_top1"] > 2 * trained["chance_top1"]
    assert trained["t2i_top1"] > 2 * trained["chance_top1"]
    assert trained["i2t_top1"] + trained["t2i_top1"] > random["i2t_top1"] + random["t2i_top1"]


def test_smoke_run_writes_its_logs(smoke_run):
    summary, cfg = smoke_run
    run = Path(summary["run"])
    for name in ("config.json", "metrics.jsonl", "loss.png", "summary.json"):
        assert (run / name).is_file(), name
    assert any((run / "tb").iterdir())
    assert (Path(cfg.out) / "command.txt").read_text().startswith("python ")
    assert summary["final"]["loss"] == summary["final"]["loss"]  # finite, not NaN
