"""The shipped sim CLIP (checkpoints/clip-sim/): loads through `load_pretrained` and its
MaskCLIP map of "red cube" peaks on a rendered red cube (one fixed render)."""

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from envs import robot
from envs.render import ensure_headless_gl
from envs.scenes.base import PALETTE_ID, Obj
from envs.scenes.tabletop_grasp import TabletopGrasp
from skills.encoders.api import EncoderConfig, load_pretrained, make_clip
from skills.encoders.simclip.corpus import render_segmented, segmentation_option
from skills.encoders.simclip.evaluate import Probe, pointing
from skills.encoders.simclip.io import WEIGHTS_FILE, encoder_config_of

SHIPPED = Path(__file__).resolve().parents[4] / "checkpoints" / "clip-sim"
pytestmark = pytest.mark.skipif(
    not (SHIPPED / WEIGHTS_FILE).is_file(), reason="no shipped checkpoints/clip-sim/ weights"
)


def _red_cube_render(size: int):
    """Tabletop seed 0 with its objects replaced by one red cube where the target stood."""
    scene = TabletopGrasp()
    variant = scene.sample(0, "id")
    target = variant.objects[0]
    cube = Obj(name="obj0", label="red cube", shape="box", size=(0.025, 0.025, 0.025),
               rgba=(*PALETTE_ID[0], 1.0), pos=target.pos[:2] + (target.pos[2] - target.half_height + 0.025,))  # fmt: skip
    variant = dataclasses.replace(variant, objects=(cube,), target="obj0")
    model, data = scene.build(variant)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, size)
    model.vis.global_.offheight = max(model.vis.global_.offheight, size)
    ensure_headless_gl()
    with mujoco.Renderer(model, size, size) as renderer:
        rgb, geom = render_segmented(
            renderer, data, model.camera(robot.HEAD_CAMERA).id, segmentation_option()
        )
    return rgb, geom == model.geom("obj0").id


def test_shipped_checkpoint_loads_through_load_pretrained():
    cfg = encoder_config_of(SHIPPED)
    assert cfg == EncoderConfig(backbone="clip", variant="sim", image_size=cfg.image_size)
    params = load_pretrained(cfg, SHIPPED / WEIGHTS_FILE)
    image_encoder, text_encoder = make_clip(cfg)
    feats = image_encoder(params, np.zeros((1, cfg.image_size, cfg.image_size, 3), np.float32))
    assert feats.shape == (1, *image_encoder.grid, text_encoder.embed_dim)
    assert (SHIPPED / WEIGHTS_FILE).stat().st_size <= 25 * 2**20


def test_shipped_maskclip_map_peaks_on_a_red_cube():
    cfg = encoder_config_of(SHIPPED)
    rgb, mask = _red_cube_render(cfg.image_size)
    assert mask.sum() > 10
    probe = Probe(cfg, load_pretrained(cfg, SHIPPED / WEIGHTS_FILE), batch=1)
    cos = probe.cosine_maps(rgb[None].astype(np.float32) / 255.0, ["red cube"])[0]
    h, w = cos.shape
    cover = mask.reshape(h, mask.shape[0] // h, w, mask.shape[1] // w).any(axis=(1, 3))
    peak = np.unravel_index(np.argmax(cos), cos.shape)
    assert cover[peak], f"peak at patch {peak}, cube patches {np.argwhere(cover).tolist()}"
    # The upsampled map's argmax pixel is on the cube, and the cube stands out of the rest of the
    # map (random-init CLIPs of this size stay near 1 standard deviation; they also often peak
    # on this salient red patch, so the peak alone says little).
    assert pointing(cos[None], mask[None])["point_pixel"] == 1.0
    contrast = (cos[cover].mean() - cos[~cover].mean()) / cos[~cover].std()
    assert contrast > 2.5, contrast
