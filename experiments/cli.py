"""The command-line convention of the scripts in experiments/: tyro over frozen config dataclasses.

Every script describes its command line as one frozen dataclass (its config, or an `Args` that
nests its configs) and calls `parse` (or `parse_with_preset`). Flags come from the dataclass
fields themselves, nested configs with dotted prefixes (`--task.reward.ee-still -20`), so no
script mirrors a config by hand. Shared pieces live here:

- `parse`: tyro with this module's number-list rule. A `ValueError` from the validation of the
  top-level dataclass, or of a config nested in it without a prefix (`Flat`), reaches the
  caller (a traceback, or `error: ...` and exit 2 where a script catches it); a prefixed nested
  config's error (`--task.command.top-down-prob 3`) is a usage error: tyro prints it, exits 2.
- `parse_with_preset`: `--preset NAME` picks the defaults that every other flag overrides.
- number lists: `tuple[float, ...]` / `tuple[int, ...]` fields take "0.3,0.45,0.6" as well as
  "0.3 0.45 0.6" (the one list parser; the device scripts pass comma lists in one word).
- `ControllerArgs`: `--controller/--checkpoint/--arm-residual-gain` with their one check.
- `REPO_ROOT` / `DEFAULT_WBC_CHECKPOINT`: packaged paths, independent of the current folder.

Library packages never import this module (imports point envs <- ... <- experiments).
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import typing
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, TypeVar

import tyro
from tyro.constructors import ConstructorRegistry, PrimitiveConstructorSpec, PrimitiveTypeInfo

T = TypeVar("T")

REPO_ROOT = Path(__file__).resolve().parents[1]


def short_commit() -> str:
    """The repo's HEAD, short, for results files ("" outside a git checkout)."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT,
                              capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return ""


# The shipped whole-body policy (a `train_wbc.py` run folder layout).
DEFAULT_WBC_CHECKPOINT = REPO_ROOT / "checkpoints" / "wbc"

# A nested dataclass field whose flags carry no prefix (`--controller`, not `--ctl.controller`).
Flat = tyro.conf.arg(name="")

registry = ConstructorRegistry()


def parse_numbers(tokens: Sequence[str], cast: Callable[[str], Any] = float) -> tuple:
    """Numbers from CLI tokens, each one number or a comma-separated list of them.

    Raises:
      ValueError: a token that is not comma-separated numbers (tyro reports it for the flag).
    """
    out = []
    for tok in tokens:
        try:
            out.extend(cast(x) for x in tok.split(",") if x.strip())
        except ValueError:
            raise ValueError(f"not comma-separated numbers: {tok!r}") from None
    return tuple(out)


@registry.primitive_rule
def _number_tuple_rule(info: PrimitiveTypeInfo) -> PrimitiveConstructorSpec | None:
    """`tuple[float, ...]` and `tuple[int, ...]`: space- and/or comma-separated numbers."""
    if typing.get_origin(info.type) is not tuple:
        return None
    args = typing.get_args(info.type)
    if len(args) != 2 or args[1] is not Ellipsis or args[0] not in (float, int):
        return None
    cast = args[0]
    return PrimitiveConstructorSpec(
        nargs="*",
        metavar=f"{cast.__name__.upper()},...",
        instance_from_str=lambda tokens: parse_numbers(tokens, cast),
        is_instance=lambda x: isinstance(x, tuple) and all(isinstance(v, int | float) for v in x),
        str_from_instance=lambda x: [",".join(str(v) for v in x)],
    )


def parse(
    cls: type[T],
    argv: Sequence[str] | None = None,
    *,
    default: T | None = None,
    description: str | None = None,
) -> T:
    """`cls` (a frozen dataclass) from the command line `argv` (None: `sys.argv[1:]`).

    Args:
      cls: the script's config or `Args` dataclass.
      argv: the arguments, without the program name.
      default: the instance whose values are the flags' defaults (None: the field defaults;
        `tyro.MISSING` in a field keeps it required).
      description: the `--help` text (the script's docstring).

    Returns:
      The parsed instance. Its own `__post_init__` (and that of `Flat` fields) raises
      `ValueError` to the caller; errors in prefixed nested configs and unparseable flags exit 2
      through tyro with the message.
    """

    # tyro renders a ValueError of a class it builds as a usage error and exits; for a function
    # it leaves the error to the caller. A one-argument function whose argument has no flag
    # prefix keeps the flags of `cls` and lets its validation errors through.
    def build(config):
        return config

    build.__annotations__ = {"config": Annotated[cls, Flat], "return": cls}
    if default is not None:
        build.__defaults__ = (default,)
    return tyro.cli(
        build,
        args=None if argv is None else list(argv),
        description=description,
        registry=registry,
    )


def parse_with_preset(
    cls: type[T],
    presets: Mapping[str, Callable[[], T]],
    argv: Sequence[str] | None = None,
    *,
    description: str | None = None,
    default_preset: str = "default",
) -> T:
    """`parse` with the defaults of `--preset NAME` (one of `presets`), read before the other flags.

    `cls` must have a `preset` field (so `--preset` shows in `--help`); `presets[name]()` builds
    the defaults, and its `preset` is set to `name`; without `--preset`, `default_preset`.
    """
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--preset", default=default_preset, choices=list(presets))
    known, _ = pre.parse_known_args(argv)
    default = dataclasses.replace(presets[known.preset](), preset=known.preset)
    return parse(cls, argv, default=default, description=description)


@dataclasses.dataclass(frozen=True)
class ControllerArgs:
    """The low-level controller a script drives (`wbc.controller.make_controller`).

    Attributes:
      controller: "wbc" (the trained whole-body policy in `checkpoint`), "decoupled" (arm by DLS
        IK, legs standing: the arm-only baseline), "body_pose" (the paper's decoupled teleop
        baseline: an operator-set trunk height and pitch, then the IK arm; scripted experts
        run through it set the body pose first, `wbc.teleop.experts.body_pose`), "artifact"
        (the exported WBC step that deploy runs, `wbc.artifact_controller`: `checkpoint` is
        an artifact folder exported at the demonstrations' gain) or "module:Class" (any
        `LowLevelController`).
      checkpoint: the WBC folder (a `train_wbc.py` run or the shipped `checkpoints/wbc`; with
        `--controller artifact` an `experiments/export.py wbc` output).
      arm_residual_gain: scale of the WBC policy's arm residual on its IK arm prior (1: as
        trained); None: the script's default (`make`). `--controller wbc` only.
    """

    controller: str = "wbc"
    checkpoint: Path = DEFAULT_WBC_CHECKPOINT
    arm_residual_gain: float | None = None

    def __post_init__(self):
        if self.arm_residual_gain is not None and self.controller != "wbc":
            raise ValueError(
                f"--arm-residual-gain applies to --controller wbc only, not {self.controller!r}"
            )

    def gain(self, *, demo: bool) -> float | None:
        """The arm residual gain the controller runs with: the given one, else for the WBC the
        demonstrations' `DEMO_ARM_RESIDUAL_GAIN` (`demo`) or 1 as trained (None, not `demo`)."""
        from wbc.controller import demo_arm_residual_gain

        if demo:
            return demo_arm_residual_gain(self.controller, self.arm_residual_gain)
        return self.arm_residual_gain

    def make(self, *, demo: bool):
        """The controller (`wbc.controller.LowLevelController`), its gain as `gain(demo=demo)`."""
        from wbc.controller import make_controller

        return make_controller(self.controller, self.checkpoint, self.gain(demo=demo))
