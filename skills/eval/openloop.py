"""Open-loop replay: a trained skill on recorded episodes' own observations, against their actions.

Closed-loop success says whether a skill works; this says how far its actions are from the
demonstrator's where the observations are exactly the recorded ones, in the action's own units
(metres of end-effector target, radians of hand orientation, m/s of twist, the gripper command).
Run on training episodes it measures the fit; on held-out ones, generalisation. A skill whose
end-effector target is centimetres off on its own training demos cannot grasp, however it is
evaluated closed loop.

Each episode is replayed as deployed (`runtime.skill.ChunkExecutor`: a chunk every step, temporal
ensembling), and the newest chunk's first action is scored as well, so the ensembling's own lag
shows separately.
Errors over the episode's last `final_seconds` (the descent and grasp of a demo that ends at the
grasp) are reported apart from the whole episode's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from runtime.skill import ChunkExecutor
from skills.act.policy import SkillObservation
from skills.data.episodes import EpisodeData
from wbc.command import COMMAND_SIZE

# Slices of the WBC command vector (`wbc.command.Command.to_array`).
TWIST, EE_POS, EE_QUAT, GRIPPER = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 11)


def quat_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T,) rotation angle [rad] between unit-normalised quaternions (w, x, y, z) of (T, 4)."""
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-9)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-9)
    dot = np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0)
    return 2.0 * np.arccos(dot)


def action_errors(pred: np.ndarray, ref: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame errors of predicted against recorded actions, both (T, A).

    WBC command vectors (A = 11) get named terms: "ee_pos_m" (Euclidean), "ee_rot_rad", "twist"
    (Euclidean over vx, vy, yaw rate), "gripper" (absolute); any action gets "abs_mean" (mean
    absolute error over its dimensions).
    """
    pred, ref = np.asarray(pred, np.float64), np.asarray(ref, np.float64)
    if pred.shape != ref.shape or pred.ndim != 2:
        raise ValueError(f"predicted {pred.shape} and recorded {ref.shape} actions differ")
    out = {"abs_mean": np.abs(pred - ref).mean(axis=1)}
    if pred.shape[1] == COMMAND_SIZE:
        out["ee_pos_m"] = np.linalg.norm(pred[:, EE_POS] - ref[:, EE_POS], axis=1)
        out["ee_rot_rad"] = quat_angle(pred[:, EE_QUAT], ref[:, EE_QUAT])
        out["twist"] = np.linalg.norm(pred[:, TWIST] - ref[:, TWIST], axis=1)
        out["gripper"] = np.abs(pred[:, GRIPPER] - ref[:, GRIPPER])[:, 0]
    return out


@dataclasses.dataclass(frozen=True)
class OpenLoopEpisode:
    """One replayed episode.

    Attributes:
      name: the episode's file name (or index).
      split: "train" or "val" as the run split its data (see `replay_dataset`), or "".
      success: the recorded episode's verdict (failed episodes are end-head negatives only).
      frames: its length.
      ensembled / newest: error name -> (whole-episode mean, final-window mean, max) of the
        deployed (temporally ensembled) action and of the newest chunk's first action.
      end_prob_final: the newest prediction's end probability averaged over the last 10 frames
        (what the end rule sees where the demo's end label is 1).
    """

    name: str
    split: str
    success: bool
    frames: int
    ensembled: dict[str, tuple[float, float, float]]
    newest: dict[str, tuple[float, float, float]]
    end_prob_final: float

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _stats(errs: dict[str, np.ndarray], final: int) -> dict[str, tuple[float, float, float]]:
    return {
        k: (round(float(v.mean()), 5), round(float(v[-final:].mean()), 5), round(float(v.max()), 5))
        for k, v in errs.items()
    }


def replay_episode(
    policy, ep: EpisodeData, *, name: str = "", split: str = "", final_seconds: float = 3.0
) -> OpenLoopEpisode:
    """Replay `policy` (a `SkillPolicy`) on one episode with images; see the module docstring."""
    if not ep.images:
        raise ValueError(f"episode {name or '?'} has no images (read it with images=True)")
    missing = [c for c in policy.cfg.cameras if c not in ep.images]
    if missing:
        raise ValueError(f"episode {name or '?'} lacks camera(s) {missing} the policy reads")
    executor = ChunkExecutor(policy.cfg.chunk_spec())  # the deployed chunking and ensembling
    deployed, newest, end_p = [], [], []
    for t in range(ep.length):
        obs = SkillObservation(
            images={c: ep.images[c][t] for c in policy.cfg.cameras}, qpos=ep.qpos[t]
        )
        chunk, end = policy(obs, ep.task_texts)
        action, _, _ = executor.step(lambda c=chunk, e=end: (c, e))
        deployed.append(np.asarray(action))
        newest.append(np.asarray(chunk[0]))
        end_p.append(float(np.asarray(end)[0]))
    final = max(1, min(ep.length, int(round(final_seconds * ep.fps))))
    return OpenLoopEpisode(
        name=name,
        split=split,
        success=bool(ep.success),
        frames=int(ep.length),
        ensembled=_stats(action_errors(np.stack(deployed), ep.action), final),
        newest=_stats(action_errors(np.stack(newest), ep.action), final),
        end_prob_final=round(float(np.mean(end_p[-10:])), 4),
    )


def summarize(episodes: Sequence[OpenLoopEpisode]) -> dict[str, Any]:
    """Per split ("train", "val", or "all"), over the successful episodes: the median over
    episodes of each error's whole-episode and final-window mean, deployed and newest."""
    out: dict[str, Any] = {}
    groups: dict[str, list[OpenLoopEpisode]] = {}
    for e in episodes:
        if e.success:
            groups.setdefault(e.split or "all", []).append(e)
    for split, eps in groups.items():
        row: dict[str, Any] = {"episodes": len(eps)}
        for which in ("ensembled", "newest"):
            names = getattr(eps[0], which).keys()
            row[which] = {
                k: {
                    "mean": round(float(np.median([getattr(e, which)[k][0] for e in eps])), 4),
                    "final": round(float(np.median([getattr(e, which)[k][1] for e in eps])), 4),
                }
                for k in names
            }
        row["end_prob_final"] = round(float(np.median([e.end_prob_final for e in eps])), 3)
        out[split] = row
    return out


def markdown(summary: dict[str, Any], title: str) -> str:
    """The summary as a table: one row per split and action path, in physical units."""
    keys = [("ee_pos_m", "EE position (m)"), ("ee_rot_rad", "hand rotation (rad)"),
            ("twist", "twist"), ("gripper", "gripper"), ("abs_mean", "mean abs (all dims)")]  # fmt: skip
    lines = [f"# {title}", "", "Median over successful episodes of the per-episode mean error; "
             "in brackets, over the final window (the grasp).", "",
             "| split | episodes | action | " + " | ".join(label for _, label in keys) +
             " | end prob. (last 10 frames) |", "|---" * (len(keys) + 4) + "|"]  # fmt: skip
    for split, row in summary.items():
        for which in ("ensembled", "newest"):
            cells = []
            for k, _ in keys:
                v = row[which].get(k)
                cells.append("–" if v is None else f"{v['mean']:.3f} ({v['final']:.3f})")
            label = "deployed (ensembled)" if which == "ensembled" else "newest chunk[0]"
            lines.append(f"| {split} | {row['episodes']} | {label} | " + " | ".join(cells) +
                         f" | {row['end_prob_final']:.2f} |")  # fmt: skip
    return "\n".join(lines) + "\n"
