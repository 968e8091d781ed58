"""`python -m envs.scenes WORLD [--seed N] [--split id|ood] [--xml PATH]`: a world's layout JSON.

Prints the layout the planner's `skills.planner.builder` reads (pipe it there to export the
scene graph) and, with --xml, writes the world's model with its HOME keyframe, so tools that
do not import the scenes (the runtime's C MuJoCo driver) can load it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from envs.scenes.registry import WORLDS, make_scene


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("world", choices=WORLDS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--split", default="id")
    p.add_argument("--xml", default="", help="also write the model (with its HOME key) here")
    a = p.parse_args(argv)
    world = make_scene(a.world)
    v = world.sample(a.seed, a.split)
    if a.xml:
        Path(a.xml).write_text(world.keyed_spec(v).to_xml())
    json.dump(world.scene_graph(v), sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
