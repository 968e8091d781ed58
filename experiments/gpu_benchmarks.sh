#!/usr/bin/env bash
# Every GPU benchmark of docs/BENCHMARKS.md, in stages that each fit one 10-minute device call.
#
#   bash experiments/gpu_benchmarks.sh wbc     # bench_wbc.py: raw env + PPO, ours vs the anchor
#   bash experiments/gpu_benchmarks.sh rest    # bench_skill.py, bench_render.py, bench_env.py
#   bash experiments/gpu_benchmarks.sh skill render   # any subset, in order
#
# The GPU machine has no network: bring its missing packages as wheels (Python 3.12, x86_64), in
# three folders so each call's upload stays under 64 MiB (carry only the ones a stage needs; with
# the shipped checkpoints the tree plus .whl/ and .whl_anchor/ is over it, so for `wbc` carry
# .whl_bench/ = .whl/ without h5py and pyopengl (bench_wbc, bench_env and train_wbc import with
# h5py blocked; brax and playground have no `import h5py`; the stage runs with MUJOCO_GL=disabled,
# so nothing imports OpenGL; with pyopengl the upload does not fit):
# `mkdir .whl_bench && ln .whl/*.whl .whl_bench/ && rm .whl_bench/h5py-* .whl_bench/pyopengl-*`):
#   .whl/         mujoco==3.17.0 mujoco-mjx==3.17.0 brax==0.14.2 jaxopt ml-collections tensorboardx
#                 trimesh mediapy tyro rich h5py pyopengl (+ their pure-Python needs)  -- all stages
#   .whl_anchor/  playground==0.2.0 lxml                                              -- `wbc`
#   .whl_lerobot/ lerobot==0.6.1 draccus gymnasium termcolor mergedeep toml pyyaml-include
#                 farama-notifications                                                 -- `skill`
# fetched with `pip download --no-deps --only-binary=:all: --python-version 3.12 --implementation cp
# --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform
# manylinux_2_17_x86_64 --platform manylinux2014_x86_64 -d <folder> <names>`. For EGL rendering
# (`render`) also the glvnd .debs in .gl/ (libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2, via
# `apt-get download`). Each benchmark runs under its own time limit (WBC_S, SKILL_S, RENDER_S,
# ENV_S seconds) and tees its log to $OUT (default runs/bench), so one that overruns still leaves
# the numbers it printed; JSON results land in $OUT as well.
set -uo pipefail
[ $# -gt 0 ] || { echo "usage: gpu_benchmarks.sh wbc|skill|render|env|rest ..." >&2; exit 2; }
for stage in "$@"; do
  case "$stage" in wbc | skill | render | env | rest) ;; *)
    echo "unknown stage $stage (wbc|skill|render|env|rest)" >&2
    exit 2
    ;;
  esac
done
OUT=${OUT:-runs/bench}
export OUT PYTHONUNBUFFERED=1 MUJOCO_GL=disabled
mkdir -p "$OUT"

# Wheels: .whl/ (core), .whl_anchor/ (playground for `wbc`), .whl_lerobot/ (lerobot for `skill`);
# split so each call's carry stays under the device's 64 MiB. Installed by device_setup.sh.
source experiments/device_setup.sh

run_wbc() {
  # ENV_COUNTS: one count or a comma list (experiments.cli reads both)
  timeout "${WBC_S:-570}" python3 experiments/bench_wbc.py --json --env-counts "${ENV_COUNTS:-8192}" \
    2>&1 | tee "$OUT/bench_wbc.log"
}
run_skill() {
  timeout "${SKILL_S:-300}" python3 experiments/bench_skill.py --json \
    2>&1 | tee "$OUT/bench_skill.log"
}
run_render() {
  nvidia_egl
  MUJOCO_GL=egl timeout "${RENDER_S:-90}" python3 experiments/bench_render.py --json \
    2>&1 | tee "$OUT/bench_render.log"
}
run_env() {
  timeout "${ENV_S:-150}" python3 experiments/bench_env.py --num-envs "${ENV_COUNTS:-4096}" \
    --steps 100 2>&1 | tee "$OUT/bench_env.log"
}

for stage in "$@"; do
  case "$stage" in
    wbc) run_wbc ;;
    skill) run_skill ;;
    render) run_render ;;
    env) run_env ;;
    rest) run_skill; run_render; run_env ;;
  esac
done
