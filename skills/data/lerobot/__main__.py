"""LeRobotDataset conversion CLI, both directions.

    python -m skills.data.lerobot export data/demos/tabletop_grasp /tmp/tabletop_lerobot
    python -m skills.data.lerobot import /tmp/some_lerobot_v3 data/demos/from_lerobot

`export` writes a folder of our `episode_<i>.hdf5` as a LeRobotDataset v3.0 (open it with
`LeRobotDataset(repo_id, root=OUT)`); `import` writes any LeRobotDataset v2.x / v3.0 folder as
`episode_<i>.hdf5` files. Both print a one-line JSON summary.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Annotated

import tyro

from skills.data.episodes import END_FRAMES, write_episode
from skills.data.lerobot import ExportConfig, export_folder, iter_lerobot


def _folder_mb(path: Path) -> float:
    return round(sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 2**20, 3)


@dataclasses.dataclass(frozen=True)
class Export:
    """Our demonstrations (episode_<i>.hdf5) -> a LeRobotDataset v3.0 folder.

    Attributes:
      data_dir: the folder of episode_<i>.hdf5 files.
      out: the LeRobotDataset folder to write (open it with `LeRobotDataset(repo_id, root=out)`).
      cfg: codec and file grouping.
    """

    data_dir: tyro.conf.Positional[Path]
    out: tyro.conf.Positional[Path]
    cfg: Annotated[ExportConfig, tyro.conf.arg(name="")] = dataclasses.field(
        default_factory=ExportConfig
    )

    def run(self) -> dict:
        t0 = time.perf_counter()
        export_folder(self.data_dir, self.out, self.cfg)
        info = json.loads((self.out / "meta" / "info.json").read_text())
        return {
            "out": str(self.out),
            "episodes": info["total_episodes"],
            "frames": info["total_frames"],
            "mb": _folder_mb(self.out),
            "seconds": round(time.perf_counter() - t0, 2),
        }


@dataclasses.dataclass(frozen=True)
class Import:
    """A LeRobotDataset (v2.0 / v2.1 / v3.0) -> our episode_<i>.hdf5 files.

    Attributes:
      src: the LeRobotDataset folder.
      out: the folder of episode files to write (must hold no episode files yet).
      end_frames: end labels on the last n frames (for datasets without our `end` column).
    """

    src: tyro.conf.Positional[Path]
    out: tyro.conf.Positional[Path]
    end_frames: int = END_FRAMES

    def run(self) -> dict:
        t0 = time.perf_counter()
        if self.out.is_dir() and any(self.out.glob("episode_*.hdf5")):
            raise FileExistsError(f"{self.out} already holds episode files")
        n = frames = 0
        for n, ep in enumerate(iter_lerobot(self.src, end_frames=self.end_frames), start=1):
            write_episode(self.out / f"episode_{n - 1}.hdf5", ep)
            frames += ep.length
        return {
            "out": str(self.out),
            "episodes": n,
            "frames": frames,
            "mb": _folder_mb(self.out) if n else 0.0,
            "seconds": round(time.perf_counter() - t0, 2),
        }


def main(argv: list[str] | None = None) -> dict:
    cmd = tyro.extras.subcommand_cli_from_dict(
        {"export": Export, "import": Import}, args=argv, description=__doc__
    )
    summary = cmd.run()
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main(sys.argv[1:])
