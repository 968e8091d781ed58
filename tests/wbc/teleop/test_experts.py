"""Scripted-expert pieces that need no simulation: joystick station keeping, base positioning,
and which controllers get them."""

import mujoco
import numpy as np
import pytest

from envs import robot
from envs.math import axis_angle_to_mat, mat_to_quat
from envs.scenes import make_scene
from envs.scenes.base import body_pos, place_in_gripper, set_free_pose
from wbc.controller import DecoupledController
from wbc.teleop.experts.config import BaseHold, ExpertConfig, expert_config_for
from wbc.teleop.experts.poses import hand_and_fixed_geoms, hand_on_fixed_surface, world_to_command
from wbc.teleop.experts.registry import make_expert
from wbc.teleop.experts.shelf import ShelfExpert
from wbc.teleop.shaping import RateLimits


def _reset_scene(task: str, seed: int = 0, split: str = "id"):
    """(scene, variant, model, data) of `task`'s variant, built and reset (`Scene.reset` runs
    `mj_forward`, so positions and contacts are current)."""
    scene = make_scene(task)
    variant = scene.sample(seed, split)
    model, data = scene.build(variant)
    scene.reset(model, data, variant)
    return scene, variant, model, data


def test_base_hold_deadzone_direction_and_cap():
    hold = BaseHold(enabled=True, gain=1.5, deadzone=0.02, max_speed=0.3)
    # Inside the deadzone the operator does not touch the joystick.
    np.testing.assert_allclose(hold.twist(np.array([0.019, 0.0]), 0.0, np.zeros(2), 0.0), 0.0)
    # Anchor 0.1 m ahead: forward, (0.1 - 0.02) * 1.5 m/s.
    np.testing.assert_allclose(
        hold.twist(np.array([0.1, 0.0]), 0.0, np.zeros(2), 0.0), [0.12, 0.0, 0.0], atol=1e-12
    )
    # Same world offset, trunk turned to face +y: the anchor is on its right (-y in its frame).
    tw = hold.twist(np.array([0.1, 0.0]), np.pi / 2, np.zeros(2), np.pi / 2)
    np.testing.assert_allclose(tw, [0.0, -0.12, 0.0], atol=1e-12)
    # Far away: capped at max_speed, still pointing at the anchor.
    tw = hold.twist(np.array([3.0, 4.0]), 0.0, np.zeros(2), 0.0)
    np.testing.assert_allclose(np.linalg.norm(tw[:2]), 0.3)
    np.testing.assert_allclose(tw[:2] / 0.3, [0.6, 0.8])
    # Heading drift: turn back towards the anchor heading, across the +-pi wrap.
    assert hold.twist(np.zeros(2), 0.2, np.zeros(2), 0.0)[2] > 0
    assert hold.twist(np.zeros(2), np.pi - 0.1, np.zeros(2), -np.pi + 0.1)[2] < 0


class _Walker:
    moves_base = True


def test_expert_config_for_gives_base_control_only_to_controllers_that_walk():
    decoupled = expert_config_for(DecoupledController())
    assert not decoupled.base_hold.enabled and decoupled.servo_gain == 0.0
    walker = expert_config_for(_Walker())
    assert walker.base_hold.enabled and walker.servo_gain > 0.0
    assert walker.servo_contact_leak > 0.0
    assert walker.hold_world and not decoupled.hold_world
    assert not ExpertConfig().base_hold.enabled  # the default keeps the base still


@pytest.mark.parametrize("task", ["ground_grasp", "trash_pickup"])
def test_floor_pick_walks_to_its_standoff_only_when_the_base_moves(task):
    scene = make_scene(task)
    variant = scene.sample(0, "id")
    obj = variant.obj(variant.target)
    walking = make_expert(scene, variant, expert_config_for(_Walker()), seed=0)
    assert walking.phases[0].name == "walk" and walking.phases[0].base_tol is not None
    goal, heading = walking.base_goal(np.zeros(2), 0.0)
    arm_base = goal + walking.cfg.command.frame_forward * np.array(
        [np.cos(heading), np.sin(heading)]
    )
    to_obj = np.asarray(obj.pos[:2]) - arm_base
    np.testing.assert_allclose(np.linalg.norm(to_obj), walking.standoff, atol=1e-9)
    np.testing.assert_allclose(np.arctan2(to_obj[1], to_obj[0]), heading, atol=1e-9)  # faces it
    standing = make_expert(scene, variant, ExpertConfig(), seed=0)
    assert "walk" not in [p.name for p in standing.phases]
    xy, yaw = standing.base_goal(np.array([0.1, 0.2]), 0.3)
    np.testing.assert_allclose(xy, [0.1, 0.2])
    assert yaw == 0.3


@pytest.mark.parametrize("task", ["tabletop_grasp", "ground_grasp", "trash_pickup"])
def test_a_pause_before_the_close_holds_the_hand_open_and_still(task):
    scene = make_scene(task)
    variant = scene.sample(0, "id")
    plain = [p.name for p in make_expert(scene, variant, ExpertConfig(), seed=0).phases]
    assert "pause" not in plain  # off by default: the demonstrations as collected so far
    expert = make_expert(scene, variant, ExpertConfig(pause_before_close=0.5), seed=0)
    names = [p.name for p in expert.phases]
    assert names == [*plain[: plain.index("close")], "pause", *plain[plain.index("close") :]]
    pause = expert.phases[names.index("pause")]
    assert pause.target is None and pause.gripper == 0.0 and pause.min_time == 0.5
    with pytest.raises(ValueError, match="pause_before_close"):
        ExpertConfig(pause_before_close=-0.1)


def _turn_trunk(model, data, yaw: float) -> None:
    """Rotate the robot's free joint about z by `yaw` (the trunk drifting under a still hand)."""
    q = robot.RobotIndex.from_model(model).root_qpos
    data.qpos[q + 3 : q + 7] = mat_to_quat(axis_angle_to_mat([0, 0, 1], yaw))
    mujoco.mj_forward(model, data)


@pytest.mark.parametrize("hold_world", [True, False])
def test_target_less_phase_holds_the_last_world_target(hold_world):
    """Closing the jaws (no target of its own): with `hold_world` the command follows the trunk's
    turn so that the hand stays on the grasp point; without it the command stays put in the
    trunk's frame."""
    scene, variant, model, data = _reset_scene("tabletop_grasp")
    cfg = ExpertConfig(
        hold_world=hold_world, rate=RateLimits(ee_speed=100.0, ee_angular_speed=100.0)
    )
    expert = make_expert(scene, variant, cfg, seed=0)
    expert.reset(model, data)
    names = [p.name for p in expert.phases]
    expert._i = names.index("down")
    expert._enter(0.0)
    expert.command(0.0, model, data)
    grasp_pos, grasp_rot = expert.phases[expert._i].target(model, data)
    expert._i = names.index("close")
    expert._enter(0.02)
    before = expert.source._target.ee_pos.copy()
    _turn_trunk(model, data, 0.3)
    expert.command(0.04, model, data)
    after = expert.source._target.ee_pos
    if hold_world:
        want, _ = world_to_command(model, data, grasp_pos, grasp_rot, cfg.command)
        np.testing.assert_allclose(after, want, atol=1e-6)
        assert np.linalg.norm(after - before) > 0.05
    else:
        np.testing.assert_allclose(after, before, atol=1e-9)


def _table_under_the_hand(model, data) -> None:
    """Lower the whole robot until its gripper is 1 cm into the table top (a world geom; moving
    the geom instead would leave MuJoCo's precomputed world-body bounds stale)."""
    top = model.geom("table_top").id
    surface = data.geom_xpos[top][2] + model.geom_size[top][2]
    lowest = min(
        data.geom_xpos[g][2] for g in (model.geom("finger_left").id, model.geom("finger_right").id)
    )
    data.qpos[robot.RobotIndex.from_model(model).root_qpos + 2] -= lowest - surface + 0.01
    mujoco.mj_forward(model, data)


def test_hand_contact_counts_fixed_surfaces_not_objects():
    scene, variant, model, data = _reset_scene("tabletop_grasp")
    masks = hand_and_fixed_geoms(model)
    assert not hand_on_fixed_surface(data, masks)  # the start: the hand up in the air
    place_in_gripper(model, data, variant.target)
    assert data.ncon > 0 and not hand_on_fixed_surface(data, masks)  # an object in the jaws
    _table_under_the_hand(model, data)
    assert hand_on_fixed_surface(data, masks)


@pytest.mark.parametrize("on_table", [False, True])
def test_servo_eases_off_instead_of_pressing_into_a_table(on_table):
    """`servo_contact_leak`: a downward correction decays while the hand touches the table,
    whatever the error; in the air it keeps integrating the error."""
    scene, variant, model, data = _reset_scene("tabletop_grasp")
    cfg = ExpertConfig(servo_gain=1.0, servo_contact_leak=5.0)
    expert = make_expert(scene, variant, cfg, seed=0)
    expert.reset(model, data)
    expert._i = [p.name for p in expert.phases].index("down")
    expert._enter(0.0)
    if on_table:
        _table_under_the_hand(model, data)
    expert._servo = np.array([0.0, 0.0, -0.05])
    ee = data.site_xpos[model.site(robot.EE_SITE).id].copy()
    target = expert.phases[expert._i].target(model, data)[0]
    if not on_table:  # the grasp point is well below the hand: the error points down
        assert target[2] < ee[2] - 0.05
    expert.command(0.02, model, data)  # one control step; within servo_max either way
    xy = 0.02 * (target[:2] - ee[:2])  # x, y integrate in both cases
    np.testing.assert_allclose(expert._servo[:2], xy, atol=1e-9)
    if on_table:
        np.testing.assert_allclose(expert._servo[2], -0.05 * np.exp(-0.1), atol=1e-9)
    else:
        np.testing.assert_allclose(expert._servo[2], -0.05 + 0.02 * (target[2] - ee[2]), atol=1e-9)


def test_events_log_a_timeout_and_a_failed_check_then_the_retry():
    """A lift that never gets there (the sim is not stepped) with the cube still on the table:
    the phase ends on its timeout, its grasp check fails, and the expert goes back to the
    approach; the log says so, which is what expert_success.py sums."""
    scene, variant, model, data = _reset_scene("tabletop_grasp")
    expert = make_expert(scene, variant, ExpertConfig(), seed=0)
    expert.reset(model, data)
    names = [p.name for p in expert.phases]
    expert._i = names.index("lift")
    expert._enter(0.0)
    timeout = expert.phases[expert._i].timeout
    t = 0.0
    while expert.phase == "lift":
        t += 0.02
        expert.command(t, model, data)
        assert t < timeout + 0.1, "the lift phase never ended"
    assert t > timeout
    assert expert.events == [(t, "lift", "timeout"), (t, "lift", "check_failed")]
    assert expert.retries == 1
    assert expert.phase == names[expert.restart_index()]


def test_shelf_retry_aims_at_where_the_object_is_now():
    scene, variant, model, data = _reset_scene("shelf_rearrange")
    expert = make_expert(scene, variant, ExpertConfig(), seed=0)
    front, go_in = expert.phases[0], expert.phases[1]
    assert (front.name, go_in.name) == ("front", "in")
    before = go_in.target(model, data)[0].copy()
    # Knock the object 5 cm sideways (as a failed grasp does), then come back out in front.
    qadr = model.jnt_qposadr[model.joint(f"{variant.target}_free").id]
    data.qpos[qadr + 1] += 0.05
    mujoco.mj_forward(model, data)
    aim = front.target(model, data)[0]
    after = go_in.target(model, data)[0]
    np.testing.assert_allclose(after - before, [0.0, 0.05, 0.0], atol=1e-9)
    np.testing.assert_allclose(aim[1:], after[1:])  # "front" lines up with the new grasp point


@pytest.mark.parametrize("task", ["shelf_rearrange", "tabletop_grasp"])
def test_only_experts_that_servo_integrate_the_hand_error(task):
    """The shelf operator sends the hand where the object is and lets the arm put it there; the
    other experts integrate the EE error into their command (`ExpertConfig.servo_gain`)."""
    scene, variant, model, data = _reset_scene(task)
    expert = make_expert(scene, variant, ExpertConfig(servo_gain=1.0), seed=0)
    expert.reset(model, data)
    for k in range(1, 4):  # the first phase's target is centimetres from the hand
        expert.command(0.02 * k, model, data)
    moved = float(np.linalg.norm(expert._servo))
    if task == "shelf_rearrange":
        assert not expert.servo and moved == 0.0
    else:
        assert expert.servo and moved > 1e-4


def test_shelf_expert_goes_in_slowly_and_pulls_out_clear_of_the_board():
    scene, variant, model, data = _reset_scene("shelf_rearrange", 3, "ood")
    expert = make_expert(scene, variant, ExpertConfig(), seed=3)
    phase = {p.name: p for p in expert.phases}
    grasp = phase["in"].target(model, data)[0]
    # Slower than the operator's rate into the shelf and while carrying.
    rate = expert.cfg.rate.ee_speed
    assert phase["in"].ee_speed < 0.5 * rate
    assert all(phase[n].ee_speed < rate for n in ("out", "level", "place"))
    # The pull-out runs at the lifted height, the object's bottom well above the board.
    o = variant.obj(variant.target)
    for name in ("lift", "out"):
        z = phase[name].target(model, data)[0][2]
        np.testing.assert_allclose(z - grasp[2], ShelfExpert.lift)
    assert grasp[2] + ShelfExpert.lift - o.half_height - variant.levels[variant.source] > 0.05
    assert phase["out"].target(model, data)[0][0] < variant.front_x - 0.05  # out of the shelf


def test_finger_drop_on_hand_made_rotations():
    from wbc.teleop.experts.poses import FORWARD, finger_drop, top_down

    # One finger box 3 cm long along the EE x axis (the approach), 8 mm thick, 12 mm tall,
    # centred on the site: pointing down it reaches 3 cm below; pointing forward, 12 mm.
    boxes = [(np.zeros(3), np.eye(3), np.array([0.03, 0.008, 0.012]))]
    np.testing.assert_allclose(finger_drop(boxes, top_down(0.4)), 0.03, atol=1e-12)
    np.testing.assert_allclose(finger_drop(boxes, FORWARD), 0.012, atol=1e-12)
    # A box centred 2 cm ahead of the site, pointing down: 5 cm.
    ahead = [(np.array([0.02, 0.0, 0.0]), np.eye(3), np.array([0.03, 0.008, 0.012]))]
    np.testing.assert_allclose(finger_drop(ahead, top_down(0.0)), 0.05, atol=1e-12)


@pytest.mark.parametrize("task, seed", [("tabletop_grasp", 1), ("ground_grasp", 0)])
def test_grasp_target_keeps_the_finger_tips_above_the_support(task, seed):
    from wbc.teleop.experts.poses import finger_boxes, finger_drop

    scene, variant, model, data = _reset_scene(task, seed)
    expert = make_expert(scene, variant, expert_config_for(_Walker()), seed=seed)
    expert.reset(model, data)
    down = next(p for p in expert.phases if p.name == "down")
    pos, rot = down.target(model, data)
    obj = variant.obj(variant.target)
    support = obj.pos[2] - obj.half_height
    lowest = pos[2] - finger_drop(finger_boxes(model, data), rot)
    assert lowest >= support + expert.surface_clearance - 1e-9
    # The real fingers reach 3 cm past the site: a top-down grasp of this 5 cm cube aimed 2.5 mm
    # above its centre (the old target) put the tips 2.5 mm into the table; now 8 mm above it.
    if task == "tabletop_grasp":
        assert obj.half_height == 0.025
        np.testing.assert_allclose(pos[2] - obj.pos[2], 0.0025 + 0.0105, atol=2e-3)


def test_trash_carry_keeps_the_grasp_orientation():
    scene, variant, model, data = _reset_scene("trash_pickup")
    expert = make_expert(scene, variant, expert_config_for(_Walker()), seed=0)
    expert.reset(model, data)
    phases = {p.name: p for p in expert.phases}
    _, grasp_rot = phases["down"].target(model, data)
    _, carry_rot = phases["to_bin"].target(model, data)
    np.testing.assert_allclose(carry_rot, grasp_rot)  # no wrist turn with the item in the jaws


@pytest.mark.parametrize("retries_left", [True, False])
def test_an_approach_that_pushes_the_object_away_gives_up_and_retries(retries_left):
    """The cube moved 3 cm under the descending hand (teleported here): with `pushed_tol` 2 cm
    the `down` phase logs "pushed" and goes back to the approach, aimed at where the cube is
    now; with no retries left it goes on. A 1 cm nudge does not count."""
    scene, variant, model, data = _reset_scene("tabletop_grasp")
    expert = make_expert(scene, variant, ExpertConfig(pushed_tol=0.02), seed=0)
    expert.reset(model, data)
    names = [p.name for p in expert.phases]
    expert._i = names.index("down")
    expert._enter(0.0)
    if not retries_left:
        expert.retries = expert.cfg.max_retries
    cube = variant.obj(variant.target).name
    start = body_pos(model, data, cube)
    expert.command(0.02, model, data)  # the phase's reference: where the cube is now
    for dx, t in ((0.01, 0.04), (0.03, 0.06)):
        set_free_pose(model, data, cube, start + [dx, 0, 0])
        mujoco.mj_forward(model, data)
        expert.command(t, model, data)
        if dx < 0.02:
            assert expert.phase == "down" and expert.events == []
    if retries_left:
        assert expert.events == [(0.06, "down", "pushed")]
        assert expert.phase == names[expert.restart_index()] and expert.retries == 1
        target, _ = expert.phases[expert._i].target(model, data)
        np.testing.assert_allclose(target[:2], start[:2] + [0.03, 0] + expert.offset[:2], atol=1e-9)
    else:
        assert expert.events == [] and expert.phase == "down"
