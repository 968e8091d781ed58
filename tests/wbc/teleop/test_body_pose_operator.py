"""The decoupled operator (`wbc.teleop.experts.body_pose`): body pose first, then the arm script;
other controllers get the plain expert; the rollout's completion clock."""

import numpy as np
import pytest

from envs.scenes import make_scene
from wbc.body_pose import BodyPoseController
from wbc.controller import DecoupledController
from wbc.teleop.experts.body_pose import BODY_PHASE, BodyPoseOperator, BodyPosePlan
from wbc.teleop.experts.config import expert_config_for
from wbc.teleop.experts.pick import GroundExpert
from wbc.teleop.experts.registry import make_expert
from wbc.teleop.rollout import RolloutConfig, run_episode


def _episode(task, controller, seed=0, max_seconds=None):
    scene = make_scene(task)
    variant = scene.sample(seed, "id")
    model, data = scene.build(variant)
    expert = make_expert(scene, variant, expert_config_for(controller), seed=seed,
                         controller=controller)  # fmt: skip
    r = run_episode(scene, variant, model, data, controller, expert, None,
                    RolloutConfig(max_seconds=max_seconds))  # fmt: skip
    return expert, r


def test_plan_picks_the_pose_from_the_target_height():
    plan = BodyPosePlan()
    assert plan.pose_for(0.03) == plan.floor_pose and plan.floor_pose[0] < 0 < plan.floor_pose[1]
    assert plan.pose_for(0.42) == (0.0, 0.0)
    assert plan.pose_for(1.0) == plan.raised_pose and plan.raised_pose[0] > 0
    assert plan.pose_for(None) == (0.0, 0.0)
    with pytest.raises(ValueError, match="floor_below=0.9 must be below raise_above=0.85"):
        BodyPosePlan(floor_below=0.9)


def test_only_body_pose_controllers_get_the_wrapper():
    scene = make_scene("ground_grasp")
    variant = scene.sample(0, "id")
    for controller in (None, DecoupledController()):
        assert type(make_expert(scene, variant, seed=0, controller=controller)) is GroundExpert
    wrapped = make_expert(scene, variant, seed=0, controller=BodyPoseController())
    assert isinstance(wrapped, BodyPoseOperator) and wrapped.pose == BodyPosePlan().floor_pose


def test_floor_target_sets_the_body_first_then_runs_the_arm_script():
    ctl = BodyPoseController()
    expert, r = _episode("ground_grasp", ctl, max_seconds=3.0)
    t_body, phase, outcome = expert.events[0]
    assert (phase, outcome) == (BODY_PHASE, "reached")
    # the slower of height (0.18 m at 0.1 m/s) and pitch (0.35 rad at 0.25 rad/s), + settle
    assert t_body == pytest.approx(1.8 + BodyPosePlan().settle_s, abs=0.1)
    assert expert.arm_start_s == t_body and ctl.body_pose == BodyPosePlan().floor_pose
    assert all(t >= t_body for t, _, _ in expert.events[1:])
    # While the body moved the arm only rode along: the hand command followed the hand.
    assert expert.phase != BODY_PHASE and not r.diverged


def test_table_target_has_no_body_phase_and_is_the_arm_only_episode():
    expert, ours = _episode("tabletop_grasp", BodyPoseController())
    _, arm_only = _episode("tabletop_grasp", DecoupledController())
    assert expert.arm_start_s == 0.0 and expert.events[0][1] != BODY_PHASE
    np.testing.assert_array_equal(ours.qpos, arm_only.qpos)
    # The completion clock: the detector first held during the episode, before its tail.
    assert ours.success and 0 < ours.first_success_s <= ours.seconds
