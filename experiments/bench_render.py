"""Camera rendering throughput per scene and resolution (head + wrist), CPU or GPU EGL.

    python experiments/bench_render.py --json                     # all scenes, 224x224 and 128x128
    python experiments/bench_render.py --json --sizes 224x224 --depth --frames 100
    python experiments/bench_render.py --scenes tabletop_grasp door_open --sizes 128x128 96x96

Prints one JSON object (also written to $OUT/bench_render.json when $OUT is set): per scene and
size, camera images/s (`images_per_s`: one image = one camera, RGB), camera sets/s
(`sets_per_s`: head + wrist), and the scene's C-MuJoCo physics steps/s for comparison; plus the
GL vendor/renderer actually used (llvmpipe = Mesa software; NVIDIA = GPU).

On the GPU machine (NVIDIA EGL, no glvnd loader / PyOpenGL installed; see shared/FACTS.md):
    MUJOCO_GL=egl LD_LIBRARY_PATH=<glvnd .so folder>:$LD_LIBRARY_PATH \
    __EGL_VENDOR_LIBRARY_FILENAMES=/usr/share/glvnd/egl_vendor.d/10_nvidia.json \
    PYTHONPATH=<mujoco + pyopengl wheels>:$PWD python experiments/bench_render.py --json
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported (headless)

import dataclasses  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Literal  # noqa: E402

if not __package__:  # `python experiments/bench_render.py`: the repo root, for `experiments.*`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco  # noqa: E402

from envs.render import CameraConfig, CameraRenderer  # noqa: E402
from envs.scenes import SCENES, make_scene  # noqa: E402
from experiments.cli import parse  # noqa: E402


def parse_size(s: str) -> tuple[int, int]:
    """(width, height) of a "WxH" size, e.g. "224x224"."""
    try:
        w, h = (int(x) for x in s.lower().split("x"))
    except ValueError:
        raise ValueError(f"size must look like 224x224, got {s!r}") from None
    return w, h


@dataclasses.dataclass(frozen=True)
class RenderBenchConfig:
    """One rendering benchmark.

    Attributes:
      scenes: scene names (`envs.scenes.SCENES`).
      sizes: camera image sizes, "WxH".
      frames: camera sets timed per scene and size.
      split: the scene variants' split.
      depth: also render depth.
      json: print only the JSON result.
    """

    scenes: tuple[str, ...] = tuple(SCENES)
    sizes: tuple[str, ...] = ("224x224", "128x128")
    frames: int = 60
    split: Literal["id", "ood"] = "id"
    depth: bool = False
    json: bool = False

    def __post_init__(self):
        unknown = [s for s in self.scenes if s not in SCENES]
        if unknown:
            raise ValueError(f"unknown scenes {unknown}; scenes: {', '.join(SCENES)}")
        if self.frames < 1:
            raise ValueError("--frames must be >= 1")
        for size in self.sizes:
            parse_size(size)


def bench_scene(name: str, size: tuple[int, int], frames: int, depth: bool, split: str) -> dict:
    scene = make_scene(name)
    v = scene.sample(0, split)
    model, data = scene.build(v)
    t = time.perf_counter()
    n_phys = 500
    for _ in range(n_phys):
        mujoco.mj_step(model, data)
    phys = n_phys / (time.perf_counter() - t)
    cfg = CameraConfig(width=size[0], height=size[1], depth=depth)
    with CameraRenderer(model, cfg) as r:
        info = r.gl_info()
        for _ in range(3):
            r.render(data)  # warm-up: context, textures
        t = time.perf_counter()
        for i in range(frames):
            data.qpos[model.jnt_qposadr[0]] += 1e-4 * (i % 2)  # keep the scene from being cached
            mujoco.mj_forward(model, data)
            r.render(data)
        dt = time.perf_counter() - t
    sets = frames / dt
    return {
        "scene": name,
        "split": split,
        "width": size[0],
        "height": size[1],
        "depth": depth,
        "cameras": len(cfg.cameras),
        "sets_per_s": round(sets, 1),
        "images_per_s": round(sets * len(cfg.cameras), 1),
        "physics_steps_per_s": round(phys, 0),
        "gl": info,
    }


def main(argv: list[str] | None = None) -> dict:
    args = parse(RenderBenchConfig, argv, description=__doc__)
    rows = []
    for name in args.scenes:
        for size in map(parse_size, args.sizes):
            row = bench_scene(name, size, args.frames, args.depth, args.split)
            rows.append(row)
            if not args.json:
                print(f"{name:16s} {size[0]}x{size[1]}  {row['images_per_s']:8.1f} images/s  "
                      f"{row['sets_per_s']:7.1f} sets/s  physics {row['physics_steps_per_s']:.0f} steps/s")  # fmt: skip
    result = {
        "date": datetime.date.today().isoformat(),
        "host": platform.node(),
        "cpus": os.cpu_count(),
        "mujoco": mujoco.__version__,
        "env": {k: os.environ.get(k, "") for k in ("MUJOCO_GL", "LP_NUM_THREADS")},
        "gl": rows[0]["gl"] if rows else {},
        "results": [{k: v for k, v in r.items() if k != "gl"} for r in rows],
    }
    text = json.dumps(result, indent=1)
    if args.json:
        print(text)
    if os.environ.get("OUT"):
        out = Path(os.environ["OUT"]) / "bench_render.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    return result


if __name__ == "__main__":
    main()
