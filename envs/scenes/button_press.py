"""Button pressing: push an ADA door-opener push plate mounted on a wall post.

The plate rides on a sprung slide joint (`button_press`) along the post's normal; it counts as
pressed past `PRESS_DEPTH`.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from envs.scenes.base import (
    Scene,
    SceneVariant,
    add_box,
    joint_qpos,
    sample_appearance,
    set_joint_qpos,
)

TRAVEL = 0.015  # [m] plate travel
PRESS_DEPTH = 0.008  # [m] pressed beyond this
# [m] World x the robot's forward-most point (the finger tips) reaches during the settle phase,
# standing at the origin with the arm tucked: the WBC's start transient carries the tips ~3 cm
# beyond where they come to rest. The front of the gripper, not the EE site, touches first.
REST_FRONT_X = 0.795
# [m] Least gap from that point to the plate's face: a nearer plate can be pressed by the settling
# robot itself, and an episode solved before the skill acts teaches and measures nothing
# (skills.eval.rollout SOLVED_AT_START).
REST_CLEARANCE = 0.015
# Post front face x ranges [m] (the plate face lies 0.042 m nearer): I.D. 1.5-6 cm of clearance
# (4.8-9.3 cm once settled), O.O.D. up to 11 cm: the skill must also reach further than shown.
_POST_X_ID = (0.852, 0.897)
_POST_X_OOD = (0.852, 0.947)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ButtonVariant(SceneVariant):
    """Adds the button: post front face x, plate centre (y, z), plate half size, colours, spring."""

    post_x: float
    button_yz: tuple[float, float]
    plate_half: tuple[float, float]
    plate_rgba: tuple[float, float, float, float]
    post_rgba: tuple[float, float, float, float]
    stiffness: float
    symbol: str

    @property
    def plate_x(self) -> float:
        """Rest x of the plate centre: in front of the post with room for the full travel."""
        return self.post_x - 0.012 - TRAVEL - 0.003

    @property
    def face_x(self) -> float:
        """x of the plate's front face at rest."""
        return self.plate_x - 0.012


class ButtonPress(Scene):
    name = "button_press"
    skill = "press_button"
    episode_seconds = 10.0
    success_latches = True  # the plate springs back; the press is the event

    def _sample(self, rng: np.random.Generator, seed: int, split: str) -> ButtonVariant:
        ood = split == "ood"
        # ADA push plates: 4.5-6 in square or 4.5 x 18 in; mounted 0.38-1.2 m high. Heights are
        # where the standing Z1 reaches with a level gripper (>= 0.25 m above the arm base).
        if ood:
            half = (float(rng.uniform(0.04, 0.055)), float(rng.uniform(0.04, 0.11)))
            yz = (float(rng.uniform(-0.2, 0.2)), float(rng.uniform(0.74, 1.05)))
            plate = (*[float(c) for c in rng.uniform(0.1, 0.9, 3)], 1.0)
            post = (*[float(c) for c in rng.uniform(0.2, 0.8, 3)], 1.0)
            x = float(rng.uniform(*_POST_X_OOD))
        else:
            half = (0.06, 0.06)
            yz = (float(rng.uniform(-0.08, 0.08)), float(rng.uniform(0.8, 0.9)))
            plate, post = (0.1, 0.3, 0.8, 1.0), (0.6, 0.6, 0.62, 1.0)
            x = float(rng.uniform(*_POST_X_ID))
        symbol = "wheelchair" if not ood else str(rng.choice(["wheelchair", "push", "door"]))
        return ButtonVariant(
            split=split,
            seed=seed,
            appearance=sample_appearance(rng, split),
            objects=(),
            target="button",
            task_text="press the door button",
            post_x=x,
            button_yz=yz,
            plate_half=half,
            plate_rgba=plate,
            post_rgba=post,
            stiffness=float(rng.uniform(150, 400) if ood else 250.0),
            symbol=symbol,
        )

    def _add_fixtures(self, spec: mujoco.MjSpec, v: ButtonVariant) -> None:
        y, z = v.button_yz
        post_h = z + 0.25
        add_box(spec.worldbody, "post", (0.05, 0.1 + v.plate_half[0], post_h / 2),
                (v.post_x + 0.05, y, post_h / 2), v.post_rgba)  # fmt: skip
        body = spec.worldbody.add_body(name="button", pos=[v.plate_x, y, z])
        body.add_joint(
            name="button_press",
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[1, 0, 0],
            range=[0, TRAVEL],
            stiffness=v.stiffness,
            springref=0.0,
            damping=5.0,
        )
        add_box(body, "button_plate", (0.012, v.plate_half[0], v.plate_half[1]), (0, 0, 0),
                v.plate_rgba).mass = 0.1  # fmt: skip
        # The printed symbol: a thin visual patch on the plate's face.
        add_box(body, "button_symbol", (0.001, 0.5 * v.plate_half[0], 0.5 * v.plate_half[1]),
                (-0.0125, 0, 0), (0.95, 0.95, 0.95, 1), collide=False)  # fmt: skip

    def success(self, model, data, variant: ButtonVariant) -> bool:
        return joint_qpos(model, data, "button_press") > PRESS_DEPTH

    def set_success_state(self, model, data, variant: ButtonVariant) -> None:
        set_joint_qpos(model, data, "button_press", 0.9 * TRAVEL)
        mujoco.mj_forward(model, data)

    def task_texts(self, variant):
        return ("door button",)  # press_button(object=...), the house graph's name for it

    def fixtures(self, v: ButtonVariant):
        return [{"name": "button", "kind": "push_button", "position":
                 [round(v.post_x, 3), round(v.button_yz[0], 3), round(v.button_yz[1], 3)]}]  # fmt: skip
