"""Export a trained policy as a `runtime` artifact.

    python experiments/export.py wbc RUN --out DIR [--arm-residual-gain G] [--platforms cpu cuda]
    python experiments/export.py skill RUN --out DIR [--episode FILE] [--golden-frames N]

`wbc`: the whole-body controller of a `train_wbc` run folder (or `checkpoints/wbc`): its whole
deploy step (`wbc.export`), loadable with `runtime.load(DIR)`. `skill`: a CLIP-ACT skill run
(`skills.export`: the chunk function with its frozen image backbone, the text tower and the
tokenizer's vocabulary; `experiments/export_skill.py`), reloaded and re-checked after writing.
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

from experiments.cli import Flat, parse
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


COMMANDS: dict[str, Callable[[list[str]], int]] = {
    "wbc": export_wbc_main,
    "skill": export_skill_main,
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    usage = f"usage: export.py {{{','.join(COMMANDS)}}} RUN --out DIR ... (KIND --help: its flags)"
    if argv[:1] in (["-h"], ["--help"]):
        print(usage + "\n" + (__doc__ or ""))
        return 0
    if not argv or argv[0] not in COMMANDS:
        print(usage, file=sys.stderr)
        return 2
    return COMMANDS[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
