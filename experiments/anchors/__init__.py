"""External baselines ("anchors") the benchmarks time on the same card as our code.

One module per anchor, each importing its optional packages lazily so the benchmarks run (and
report the anchor as skipped) where they are missing: `playground_go1` (Brax PPO on MuJoCo
Playground's Go1 joystick env, for bench_wbc.py) and `lerobot_act` (LeRobot's PyTorch ACT, for
bench_skill.py).
"""
