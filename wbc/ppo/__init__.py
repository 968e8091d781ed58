"""PPO for the whole-body controller.

`config` (PPOConfig), `losses` (GAE and the clipped objective), `rollout` (a scan of the behaviour
policy), `state` (TrainState, optimiser, warm start), `train` (`make_train_step`, the pure step),
`sharding` (the env mesh), `evaluator` (deterministic episodes), `logger` (metrics files) and
`loop` (`train`, the plain-Python outer loop).
"""
