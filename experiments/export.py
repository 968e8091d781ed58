"""Export a trained policy as a `runtime` artifact.

    python experiments/export.py wbc RUN --out DIR [--arm-residual-gain G] [--platforms cpu cuda]
    python experiments/export.py skill RUN --out DIR [--episode FILE] [--golden-frames N]
    python experiments/export.py shipped --out artifacts [--skill pick=tabletop_grasp ...]

`wbc`: the whole-body controller of a `train_wbc` run folder (or `checkpoints/wbc`): its whole
deploy step (`wbc.export`), loadable with `runtime.load(DIR)`. `skill`: a CLIP-ACT skill run
(`skills.export`: the chunk function with its frozen image backbone, the text tower and the
tokenizer's vocabulary; `experiments/export_skill.py`), reloaded and re-checked after writing.
`shipped`: the folder `experiments/deploy.py --artifacts` reads, from what `checkpoints/` ships:
the shipped WBC exported to `wbc/artifact/` at the arm residual gain the demonstrations were
collected through (`wbc.controller.DEMO_ARM_RESIDUAL_GAIN`, so every skill meets the arm it was
trained on; `checkpoints/wbc/artifact` is the policy as trained, gain 1), and each deploy skill
exported from its shipped training folder to `skills/<skill>/` (a skill whose folder is not shipped is listed as skipped,
and deploy then stops at it).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated

if not __package__:  # `python experiments/export.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tyro

from experiments.cli import DEFAULT_WBC_CHECKPOINT, REPO_ROOT, Flat, parse
from wbc.controller import DEMO_ARM_RESIDUAL_GAIN
from wbc.export import ExportConfig, export_wbc


@dataclasses.dataclass(frozen=True)
class WBCArgs:
    """Command line of `export.py wbc`.

    Attributes:
      run_dir: a whole_body run directory of train_wbc (or the shipped checkpoints/wbc).
      out: the artifact folder to write (created; files in it are overwritten).
      export: what to export (arm residual gain, platforms, golden steps, seed).
    """

    run_dir: tyro.conf.Positional[Path]
    out: Path
    export: Annotated[ExportConfig, Flat] = ExportConfig()


def export_wbc_main(argv: list[str]) -> int:
    try:
        args = parse(WBCArgs, argv, description=__doc__)
    except ValueError as e:  # ExportConfig's own checks
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not (args.run_dir / "config.json").is_file():
        print(f"error: {args.run_dir} is not a train_wbc run directory", file=sys.stderr)
        return 2
    manifest = export_wbc(args.run_dir, args.out, args.export)
    size = sum(p.stat().st_size for p in args.out.iterdir() if p.is_file())
    print(f"wrote {args.out} ({manifest.name}, {len(manifest.files) + 1} files, {size} bytes)")
    return 0


def export_skill_main(argv: list[str]) -> int:
    from experiments import export_skill

    print(json.dumps(export_skill.main(export_skill.parse_args(argv))))
    return 0


# The scene whose shipped skill each house skill runs by default: the house's trash lies on the
# floor (the ground grasp's pick), and its bins take it as the trash scene's place does.
DEPLOY_SKILLS = {"pick": "ground_grasp", "place": "trash_pickup", "open_door": "door_open",
                 "press_button": "button_press"}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class ShippedArgs:
    """Command line of `export.py shipped`.

    Attributes:
      out: the deploy folder to write (`deploy.py --artifacts OUT`).
      shipped: the folder of shipped skills, one `<scene>/` per trained skill.
      wbc: the WBC training checkpoint exported to `OUT/wbc/artifact/`.
      arm_residual_gain: its arm residual scale (default: the demonstrations').
      skill: `skill=scene` pairs replacing the defaults (`DEPLOY_SKILLS`), e.g. `pick=tabletop_grasp`.
    """

    out: Path
    shipped: Path = REPO_ROOT / "checkpoints" / "skills"
    wbc: Path = DEFAULT_WBC_CHECKPOINT
    arm_residual_gain: float = DEMO_ARM_RESIDUAL_GAIN
    skill: tuple[str, ...] = ()


def deploy_skills(pairs: tuple[str, ...]) -> dict[str, str]:
    """`DEPLOY_SKILLS` with `skill=scene` overrides; a scene that trains another skill is refused."""
    from skills.data.texts import SCENE_SKILLS

    chosen = dict(DEPLOY_SKILLS)
    for pair in pairs:
        skill, sep, scene = pair.partition("=")
        if not sep or skill not in DEPLOY_SKILLS:
            raise ValueError(
                f"--skill {pair!r}: expected SKILL=SCENE with SKILL one of {sorted(DEPLOY_SKILLS)}"
            )
        if SCENE_SKILLS.get(scene) != skill:
            trains = sorted(s for s, k in SCENE_SKILLS.items() if k == skill)
            raise ValueError(
                f"--skill {pair!r}: scene {scene!r} does not train {skill!r} (scenes that do: {trains})"
            )
        chosen[skill] = scene
    return chosen


def export_shipped_main(argv: list[str]) -> int:
    import shutil

    from experiments import export_skill

    try:
        args = parse(ShippedArgs, argv, description=__doc__)
        chosen = deploy_skills(args.skill)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not (args.wbc / "config.json").is_file():
        print(f"error: {args.wbc} is not a train_wbc run directory", file=sys.stderr)
        return 2
    wbc_out = args.out / "wbc" / "artifact"
    shutil.rmtree(wbc_out, ignore_errors=True)
    export_wbc(args.wbc, wbc_out, ExportConfig(arm_residual_gain=args.arm_residual_gain))
    report: dict[str, object] = {
        "out": str(args.out),
        "wbc": str(args.wbc),
        "arm_residual_gain": args.arm_residual_gain,
        "skills": {},
        "skipped": {},
    }
    for skill, scene in chosen.items():
        folder = args.shipped / scene
        if not (folder / "config.json").is_file():
            report["skipped"][skill] = f"no shipped skill at {folder}"
            continue
        dest = args.out / "skills" / skill
        export_skill.main(export_skill.ExportSkillArgs(run=folder, out=dest, name=skill))
        report["skills"][skill] = {"from": str(folder), "artifact": str(dest)}
    print(json.dumps(report))
    return 0


COMMANDS: dict[str, Callable[[list[str]], int]] = {
    "wbc": export_wbc_main,
    "skill": export_skill_main,
    "shipped": export_shipped_main,
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    usage = (
        f"usage: export.py {{{','.join(COMMANDS)}}} [RUN] --out DIR ... (KIND --help: its flags)"
    )
    if argv[:1] in (["-h"], ["--help"]):
        print(usage + "\n" + (__doc__ or ""))
        return 0
    if not argv or argv[0] not in COMMANDS:
        print(usage, file=sys.stderr)
        return 2
    return COMMANDS[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
