"""collect -> train -> closed-loop evaluation on one tiny demonstration: a tiny policy that overfits
it reproduces the demonstration's first steps on its scene, and eval_skill reports and writes its
files (JSON, table, contact sheet, video), refusing demonstration seeds unless told."""

import dataclasses
import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from envs.render import CameraConfig, CameraRenderer  # noqa: E402
from envs.scenes import make_scene  # noqa: E402
from experiments import eval_skill, train_skill  # noqa: E402
from experiments.cli import ControllerArgs  # noqa: E402
from experiments.collect_demos import CollectConfig, collect  # noqa: E402
from skills.act.policy import SkillRunner, load_policy  # noqa: E402
from skills.data.episodes import read_episode  # noqa: E402
from skills.eval.rollout import ClosedLoopConfig, run_closed_loop  # noqa: E402
from wbc.controller import DecoupledController  # noqa: E402

SEED, SIZE, HZ = 5, 32, 25.0


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("skill")
    collect(CollectConfig(task="button_press", episodes=1, seed=SEED, out=root / "demos",
                          image_size=SIZE, record_hz=HZ, progress=False,
                          control=ControllerArgs(controller="decoupled")))  # fmt: skip
    cfg = train_skill.get_config("smoke")
    cfg = dataclasses.replace(
        cfg, data=root / "demos", synthetic=False, runs_dir=root / "runs",
        cache_dir=root / "cache", quiet=True,
        train=dataclasses.replace(cfg.train, steps=400, val_every=400, ckpt_every=400,
                                  log_every=100),
    )  # fmt: skip
    summary = train_skill.main(cfg)
    return root, summary


def test_overfit_policy_reproduces_the_demo_start_closed_loop(trained):
    root, summary = trained
    demo = read_episode(root / "demos" / "episode_0.hdf5")
    assert summary["last"]["train/l1"] < 0.5 * summary["first"]["val/l1"]
    policy = load_policy(summary["run_dir"])
    scene = make_scene("button_press")
    variant = scene.sample(SEED, "id")
    model, data = scene.build(variant)
    cam = CameraConfig(width=SIZE, height=SIZE, rate_hz=HZ)
    with CameraRenderer(model, cam) as renderer:
        ep = run_closed_loop(
            scene, variant, model, data, DecoupledController(),
            SkillRunner(policy, scene.task_texts(variant)), renderer,
            ClosedLoopConfig(policy_hz=HZ, max_seconds=0.8),
        )  # fmt: skip
    k = len(ep.actions)
    assert k >= 10
    scale = demo.action.std(axis=0) + 1e-2
    err = np.abs(ep.actions[:k] - demo.action[:k]) / scale
    # The end-effector targets (the part a press is made of) follow the demonstration's.
    assert float(np.mean(err[:, 3:10])) < 0.35, err.mean(axis=0)


def test_eval_skill_writes_its_report_and_guards_demo_seeds(trained, tmp_path):
    root, summary = trained
    args = [summary["run_dir"], "--episodes", "1", "--max-seconds", "0.6", "--videos", "1",
            "--sheet-episodes", "1", "--no-progress", "--controller", "decoupled",
            "--out", str(tmp_path)]  # fmt: skip
    with pytest.raises(ValueError, match="training demonstrations"):
        eval_skill.main([*args, "--seed", str(SEED)])
    res = eval_skill.main([*args, "--seed", str(SEED), "--allow-demo-seeds"])
    assert res["task"] == "button_press" and res["image_size"] == SIZE
    assert res["policy_hz"] == HZ
    s = res["splits"]["id"]
    assert s["episodes"] == 1 and sum(s["end_reasons"].values()) == 1
    saved = json.loads((tmp_path / "eval.json").read_text())
    assert saved["episodes"]["id"][0]["seed"] == SEED
    assert "| id |" in (tmp_path / "EVAL.md").read_text()
    assert (tmp_path / "contact_sheet_id.png").stat().st_size > 0
    assert (tmp_path / "videos" / f"id_{SEED}.mp4").stat().st_size > 0


def test_a_shipped_skill_is_small_loads_anywhere_and_keeps_its_demo_seeds(trained, tmp_path):
    from experiments import ship_skill
    from skills.act.checkpoint import load_meta

    root, summary = trained
    out = tmp_path / "skills" / "button_press"
    shipped = ship_skill.main([summary["run_dir"], "--out", str(out)])
    assert shipped["task"] == "button_press" and (out / "command.txt").is_file()
    demos = json.loads((out / "demos.json").read_text())
    assert demos["seeds"] == [["id", SEED]] and demos["image_size"] == SIZE and demos["fps"] == HZ
    meta, _ = load_meta(out)
    assert meta["backbone"]["weights"] is None  # the smoke backbone: a seeded init, no file
    a, b = load_policy(summary["run_dir"]), load_policy(out)
    obs = {"images": {c: np.zeros((SIZE, SIZE, 3), np.uint8) for c in a.cfg.cameras},
           "qpos": demo_qpos(root)}  # fmt: skip
    np.testing.assert_array_equal(a(obs, ["door button"])[0], b(obs, ["door button"])[0])
    args = [str(out), "--episodes", "1", "--no-progress", "--seed", str(SEED),
            "--out", str(tmp_path / "e")]  # fmt: skip
    with pytest.raises(ValueError, match="training demonstrations"):
        eval_skill.main(args)


def demo_qpos(root):
    return read_episode(root / "demos" / "episode_0.hdf5", images=False).qpos[0]


def test_recorded_backbone_files_resolve_in_the_repository(tmp_path, monkeypatch):
    from skills.act.backbone import REPO_ROOT, resolve_weights

    rel = "checkpoints/clip-sim/clip_sim.msgpack"
    monkeypatch.chdir(tmp_path)  # anywhere but the repository
    assert resolve_weights(rel) == str(REPO_ROOT / rel) and resolve_weights(None) is None
    assert resolve_weights("/nowhere/x.msgpack") == "/nowhere/x.msgpack"


def test_a_shipped_skill_exports_for_deploy_without_its_dataset(trained, tmp_path):
    """`export.py shipped` on a fresh checkout: the golden inputs come from the shipped folder's
    own frames, the WBC is exported at the demonstrations' arm residual gain, skills not shipped
    are listed as skipped."""
    import runtime
    from experiments import export, ship_skill

    root, summary = trained
    shipped = tmp_path / "skills"
    ship_skill.main([summary["run_dir"], "--out", str(shipped / "button_press")])
    demos = root / "demos"
    demos.rename(root / "demos.away")  # the dataset is not part of a checkout
    try:
        rc = export.main(["shipped", "--out", str(tmp_path / "deploy"), "--shipped", str(shipped)])
    finally:
        (root / "demos.away").rename(demos)
    assert rc == 0
    art = runtime.load(tmp_path / "deploy" / "skills" / "press_button")
    assert art.manifest.name == "press_button"
    wbc = runtime.load(tmp_path / "deploy" / "wbc" / "artifact").manifest
    assert wbc.robot.action_scale[-6:] == (0.0,) * 6  # the IK arm the demos were collected with
    assert not (tmp_path / "deploy" / "skills" / "pick").exists()


def test_deploy_skill_overrides_must_name_a_scene_that_trains_the_skill():
    from experiments.export import DEPLOY_SKILLS, deploy_skills

    assert deploy_skills(("pick=tabletop_grasp",)) == {**DEPLOY_SKILLS, "pick": "tabletop_grasp"}
    with pytest.raises(ValueError, match="does not train 'pick'"):
        deploy_skills(("pick=button_press",))
    with pytest.raises(ValueError, match="SKILL=SCENE"):
        deploy_skills(("grasp",))


def test_chunking_overrides_reach_the_runner_and_bad_combinations_are_refused(trained, tmp_path):
    root, summary = trained
    args = [summary["run_dir"], "--episodes", "1", "--max-seconds", "0.4", "--videos", "0",
            "--sheet-episodes", "0", "--no-progress", "--controller", "decoupled",
            "--seed", str(SEED), "--allow-demo-seeds", "--out", str(tmp_path)]  # fmt: skip
    res = eval_skill.main([*args, "--no-ensemble", "--action-steps", "5"])
    assert res["chunking"]["ensemble_coeff"] is None and res["chunking"]["action_steps"] == 5
    res = eval_skill.main([*args, "--ensemble-coeff", "-0.1"])
    assert res["chunking"]["ensemble_coeff"] == -0.1 and res["chunking"]["action_steps"] == 1
    with pytest.raises(ValueError, match="exclude each other"):
        eval_skill.main([*args, "--no-ensemble", "--ensemble-coeff", "0.0"])
    with pytest.raises(ValueError, match="--action-steps applies with --no-ensemble"):
        eval_skill.main([*args, "--action-steps", "5"])


def test_openloop_replay_of_the_training_demo_is_close_and_written(trained, tmp_path):
    """The overfit policy replayed on its one training demo: its end-effector targets stay near
    the demo's, the episode is tagged as training data, and the report files are written."""
    from experiments import openloop_skill

    root, summary = trained
    doc = openloop_skill.main([summary["run_dir"], "--data", str(root / "demos"),
                               "--episodes", "1", "--out", str(tmp_path)])  # fmt: skip
    assert doc["trained_on_data"] and [e["split"] for e in doc["episodes"]] == ["train"]
    ep = doc["episodes"][0]
    demo = read_episode(root / "demos" / "episode_0.hdf5", images=False)
    spread = float(np.linalg.norm(demo.action[:, 3:6].std(axis=0)))
    assert ep["frames"] == demo.length
    assert ep["newest"]["ee_pos_m"][0] < spread, (ep["newest"], spread)
    assert set(doc["summary"]) == {"train"} and (tmp_path / "OPENLOOP.md").is_file()
    with pytest.raises(FileNotFoundError, match="no such folder"):
        openloop_skill.main([summary["run_dir"], "--data", str(tmp_path / "none")])
