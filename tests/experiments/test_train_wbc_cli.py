"""`experiments/train_wbc.py`: `--preset` picks the defaults, then the config's own nested flags
(`--task.reward.*`, `--task.command.*`, `--ppo.*`) override them; bad input is rejected."""

import dataclasses
import re

import pytest

from experiments.train_wbc import Args, cpu, main, parse_args, run_config, smoke


def test_reward_overrides_apply_and_reject_bad_items(capsys):
    base = smoke()
    args = parse_args(
        [
            "--preset",
            "smoke",
            "--task.reward.tracking-ee-pos-fine",
            "1.5",
            "--task.reward.alive",
            "-1",
        ]
    )
    reward = args.run.task.reward
    assert reward.tracking_ee_pos_fine == 1.5 and reward.alive == -1.0
    assert reward.tracking_lin_vel == base.task.reward.tracking_lin_vel
    assert dataclasses.replace(args.run, task=base.task) == base  # nothing else moved
    assert parse_args(["--preset", "smoke"]).run == base
    with pytest.raises(SystemExit):
        parse_args(["--preset", "smoke", "--task.reward.no-such-term", "1"])
    with pytest.raises(SystemExit):
        parse_args(["--preset", "smoke", "--task.reward.alive", "abc"])
    assert "abc" in capsys.readouterr().err


def test_command_overrides_and_the_configs_own_checks(capsys):
    args = parse_args(
        ["--task.command.top-down-prob", "0.3", "--task.command.gripper-close-prob", "0.5"]
    )
    command = args.run.task.command
    assert (command.top_down_prob, command.gripper_close_prob) == (0.3, 0.5)
    # Tuple fields are flags too (NAME=VALUE overrides took numbers only).
    radius = parse_args(["--task.command.ee-radius", "0.4", "0.7"]).run.task.command.ee_radius
    assert radius == (0.4, 0.7)
    with pytest.raises(SystemExit):  # CommandConfig's own check
        parse_args(["--task.command.top-down-prob", "3"])
    assert "not in [0, 1]" in re.sub(r"[\s│]+", " ", capsys.readouterr().err)  # tyro wraps it


def test_preset_then_overrides_and_mode_naming():
    args = parse_args(["--preset", "cpu", "--ppo.num-envs", "32", "--task.mode", "decoupled"])
    assert args.preset == "cpu"
    assert args.run.ppo == dataclasses.replace(cpu().ppo, num_envs=32)
    assert run_config(args).name == "cpu-decoupled"  # a run in another mode is named after it
    named = parse_args(["--preset", "cpu", "--task.mode", "decoupled", "--name", "mine"])
    assert run_config(named).name == "mine"
    with pytest.raises(SystemExit):
        parse_args(["--preset", "huge"])


def test_init_from_and_resume_are_exclusive():
    with pytest.raises(ValueError, match="--init-from starts a new run"):
        main(
            Args(
                preset="smoke",
                resume="runs/wbc/x",
                run=dataclasses.replace(smoke(), init_from="checkpoints/wbc"),
            )
        )
    with pytest.raises(ValueError, match="--init-from starts a new run"):
        parse_args(["--preset", "smoke", "--init-from", "checkpoints/wbc", "--resume", "x"])
