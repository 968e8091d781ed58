"""Run reports: PNG plots from `metrics.jsonl` and a rollout video of a policy.

Both read only files a run directory holds (and, for the video, the policy), so the notebook and
`experiments/eval_wbc.py` use them too.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np


def read_metrics(run_dir: str | Path) -> list[dict]:
    path = Path(run_dir) / "metrics.jsonl"
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist (not a training run directory?)")
    rows = []
    for i, line in enumerate(path.read_text().splitlines()):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as e:
                raise ValueError(f"{path}:{i + 1}: malformed JSON line: {e}") from None
    return rows


def _series(rows: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    pts = [(r["env_steps"], r[key]) for r in rows if key in r and r[key] is not None]
    if not pts:
        return np.zeros(0), np.zeros(0)
    x, y = zip(*pts, strict=True)
    return np.asarray(x), np.asarray(y, dtype=float)


def plot_run(run_dir: str | Path) -> list[Path]:
    """Write reward curves, per-term rewards and tracking errors as PNGs into `run_dir/plots/`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    rows = read_metrics(run_dir)
    out = run_dir / "plots"
    out.mkdir(exist_ok=True)
    written = []

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for key, label in (
        ("train/reward_mean", "train reward / step"),
        ("eval/episode_return", "eval return"),
    ):
        x, y = _series(rows, key)
        (ax[0] if key.startswith("train") else ax[1]).plot(x, y, label=label)
    x, y = _series(rows, "train/episode_return")
    ax[1].plot(x, y, label="train episode return", alpha=0.6)
    for a in ax:
        a.set_xlabel("env steps")
        a.legend()
        a.grid(alpha=0.3)
    fig.suptitle(run_dir.name)
    written.append(save_figure(fig, out / "reward.png"))

    terms = sorted(
        {k for r in rows for k in r if k.startswith("reward/") or k.startswith("eval/reward/")}
    )
    train_terms = [k for k in terms if k.startswith("reward/")] or [
        k for k in terms if k.startswith("eval/")
    ]
    if train_terms:
        n = len(train_terms)
        cols = 4
        fig, axes = plt.subplots(
            (n + cols - 1) // cols, cols, figsize=(14, 2.6 * ((n + cols - 1) // cols))
        )
        for a, k in zip(np.ravel(axes), train_terms, strict=False):
            a.plot(*_series(rows, k))
            a.set_title(k, fontsize=9)
            a.grid(alpha=0.3)
        for a in np.ravel(axes)[n:]:
            a.axis("off")
        fig.tight_layout()
        written.append(save_figure(fig, out / "reward_terms.png"))

    track = (
        "track/ee_pos_err",
        "track/vx_err",
        "track/yaw_rate_err",
        "track/ee_ori_err_deg",
        "track/base_height",
    )
    fig, axes = plt.subplots(1, len(track), figsize=(4 * len(track), 3.2))
    for a, k in zip(axes, track, strict=True):
        for prefix, style in (("", "-"), ("eval/", "o-")):
            x, y = _series(rows, prefix + k)
            if len(x):
                a.plot(x, y, style, label=prefix + k, markersize=3)
        a.set_title(k, fontsize=9)
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    written.append(save_figure(fig, out / "tracking.png"))
    return written


def save_figure(fig, path: str | Path, dpi: int = 90) -> Path:
    """Lay out, write (making the folder) and close a matplotlib figure; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def render_rollout(
    env,
    policy: Callable,
    path: str | Path,
    *,
    seconds: float = 4.0,
    seed: int = 0,
    size: tuple[int, int] = (320, 240),
) -> Path:
    """Roll the deterministic policy in the MJX env and render it with C MuJoCo (tracking camera).

    Writes mp4 (imageio-ffmpeg) or, when no encoder is available, a GIF next to `path`.
    """
    import imageio.v2 as imageio
    import jax
    import jax.numpy as jnp
    import mujoco

    from envs.render import ensure_headless_gl

    ensure_headless_gl()
    steps = int(seconds / env.cfg.ctrl_dt)

    @jax.jit
    def run(key):
        def body(s, _):
            a = policy(s.obs.actor) if env.action_size else jnp.zeros(0)
            s = env.step(s, a)
            return s, (s.data.qpos, s.info.command.ee_pos)

        return jax.lax.scan(body, env.reset(key), None, length=steps)[1]

    qpos, _ = jax.device_get(run(jax.random.PRNGKey(seed)))
    model = env.mj_model
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = model.body("trunk").id
    cam.distance, cam.elevation, cam.azimuth = 2.2, -20.0, 135.0
    frames = []
    with mujoco.Renderer(model, height=size[1], width=size[0]) as renderer:
        for q in qpos[:: max(1, int(round(1 / (30 * env.cfg.ctrl_dt))))]:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=cam)
            frames.append(renderer.render().copy())
    path = Path(path)
    try:
        imageio.mimwrite(path, frames, fps=30, macro_block_size=1)
    except Exception:  # noqa: BLE001 - no ffmpeg backend: fall back to GIF
        path = path.with_suffix(".gif")
        imageio.mimwrite(path, frames, duration=1 / 30)
    return path
