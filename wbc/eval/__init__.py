"""WBC evaluation: a fixed command grid rolled out in `whole_body`, `decoupled` and `arm_only` modes.

`grid` builds the commands, `rollout` fixes them in the env and rolls the policy, `stats` turns the
trace into per-mode statistics, `run` evaluates a trained run, `report` writes JSON, markdown and
the workspace plot.
"""
