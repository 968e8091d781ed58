"""train_skill's encoder default: the shipped sim CLIP when no real CLIP weights are given."""

from pathlib import Path

from experiments.train_skill import TrainSkillConfig


def test_clip_without_weights_uses_the_shipped_sim_clip():
    cfg = TrainSkillConfig(data=Path("unused"))
    assert cfg.uses_sim_clip
    assert cfg.backbone_weights is not None and cfg.backbone_weights.is_file()
    enc = cfg.encoder_config
    assert (enc.backbone, enc.variant, enc.image_size) == ("clip", "sim", 128)


def test_given_weights_other_backbones_and_smoke_do_not_use_it(tmp_path):
    weights = tmp_path / "clip.msgpack"
    assert TrainSkillConfig(data=Path("unused"), weights=weights).backbone_weights == weights
    assert TrainSkillConfig(data=Path("unused"), variant="B/16").backbone_weights is None
    resnet = TrainSkillConfig(data=Path("unused"), backbone="resnet18", cross_attention=False)
    assert not resnet.uses_sim_clip and resnet.backbone_weights is None
    assert not TrainSkillConfig(data=Path("unused"), preset="smoke").uses_sim_clip
