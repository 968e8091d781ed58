"""WBC evaluation: a fixed command grid rolled out in `whole_body`, `decoupled` and `arm_only` modes.

`grid` builds the commands, `rollout` fixes them in the env and rolls the policy, `stats` turns the
trace into per-mode statistics, `run` evaluates a trained run, `report` writes JSON, markdown and
the workspace plot.
"""

# merge shim: re-exports for importers outside this change; the lead rewrites them
from wbc.eval.grid import REACH_ORIENTATIONS, EvalConfig, EvalGrid, make_grid, reach_targets
from wbc.eval.report import (
    load_result,
    markdown_table,
    result_from_dict,
    result_to_dict,
    workspace_plot,
    write_report,
)
from wbc.eval.rollout import (
    CPU_CHUNK,
    Policy,
    Trace,
    eval_task,
    fix_command,
    rollout_grid,
    run_grid,
)
from wbc.eval.run import evaluate_mode, evaluate_run
from wbc.eval.stats import EvalResult, ModeResult, Stat, summarize, window_sway

__all__ = [
    "CPU_CHUNK",
    "REACH_ORIENTATIONS",
    "EvalConfig",
    "EvalGrid",
    "EvalResult",
    "ModeResult",
    "Policy",
    "Stat",
    "Trace",
    "eval_task",
    "evaluate_mode",
    "evaluate_run",
    "fix_command",
    "load_result",
    "make_grid",
    "markdown_table",
    "reach_targets",
    "result_from_dict",
    "result_to_dict",
    "rollout_grid",
    "run_grid",
    "summarize",
    "window_sway",
    "workspace_plot",
    "write_report",
]
