"""The exported WBC step as a scene controller: it commands what the in-process controller does."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from envs.scenes import make_scene
from wbc.artifact_controller import ArtifactController, artifact_dir
from wbc.controller import DEFAULT_WBC_CHECKPOINT, make_controller
from wbc.teleop.experts.config import expert_config_for
from wbc.teleop.experts.registry import make_expert


def test_artifact_controller_matches_the_in_process_policy():
    """The shipped artifact (gain 1) against the checkpoint it was exported from, on the same
    states of an expert's ground grasp: the same joint and gripper targets."""
    scene = make_scene("ground_grasp")
    v = scene.sample(3, "id")
    model, data = scene.build(v)
    art = make_controller("artifact", DEFAULT_WBC_CHECKPOINT)
    ref = make_controller("wbc", DEFAULT_WBC_CHECKPOINT, 1.0)
    assert isinstance(art, ArtifactController) and art.moves_base
    scene.reset(model, data, v)
    art.reset(model, data)
    ref.reset(model, data)
    expert = make_expert(scene, v, expert_config_for(ref), seed=3, controller=ref)
    expert.reset(model, data)
    substeps = int(round(1 / (50 * model.opt.timestep)))
    worst = 0.0
    for k in range(120):
        cmd = expert.command(k / 50, model, data)
        ctrl_art, ctrl_ref = art(data, cmd), ref(data, cmd)
        worst = max(worst, float(np.abs(ctrl_art - ctrl_ref).max()))
        data.ctrl[:] = ctrl_ref
        mujoco.mj_step(model, data, nstep=substeps)
    assert worst < 1e-4, worst


def test_artifact_controller_refuses_other_gains_and_missing_artifacts(tmp_path):
    with pytest.raises(FileNotFoundError, match="no WBC artifact at .*export one"):
        artifact_dir(tmp_path)
    ctl = ArtifactController(DEFAULT_WBC_CHECKPOINT)
    scene = make_scene("tabletop_grasp")
    v = scene.sample(0, "id")
    model, data = scene.build(v)
    model.actuator_gainprm[0, 0] *= 2.0  # a scene whose first leg servo is twice as stiff
    with pytest.raises(ValueError, match=r"robot\.kp\[0\] .* the scene's actuator has"):
        ctl.reset(model, data)
    with pytest.raises(RuntimeError, match="reset"):
        ArtifactController(DEFAULT_WBC_CHECKPOINT)(data, None)
