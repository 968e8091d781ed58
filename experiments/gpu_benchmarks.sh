#!/usr/bin/env bash
# Every GPU benchmark of docs/BENCHMARKS.md, in stages that each fit one 10-minute device call.
#
#   bash experiments/gpu_benchmarks.sh wbc     # bench_wbc.py: raw env + PPO, ours vs the anchor
#   bash experiments/gpu_benchmarks.sh rest    # bench_skill.py, bench_render.py, bench_env.py
#   bash experiments/gpu_benchmarks.sh skill render   # any subset, in order
#
# Expects the wheels of the GPU machine's missing packages in .whl/ and, for EGL rendering, the
# glvnd .debs in .gl/ (docs/BENCHMARKS.md says how to fetch both). Each benchmark runs under its
# own time limit and tees its log to $OUT (default runs/bench), so one that overruns still leaves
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
# split so each call's carry stays under the device's 64 MiB.
if [ -d .whl ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site \
    .whl*/*.whl || exit 1
  export PYTHONPATH=/tmp/site:$PWD
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv >"$OUT/gpu.txt" 2>&1
git rev-parse HEAD >>"$OUT/gpu.txt" 2>/dev/null

run_wbc() {
  timeout "${WBC_S:-570}" python3 experiments/bench_wbc.py --json --env-counts "${ENV_COUNTS:-8192}" \
    2>&1 | tee "$OUT/bench_wbc.log"
}
run_skill() {
  timeout "${SKILL_S:-300}" python3 experiments/bench_skill.py --json \
    2>&1 | tee "$OUT/bench_skill.log"
}
run_render() {
  if [ -d .gl ]; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
    export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/share/glvnd/egl_vendor.d/10_nvidia.json
    [ -f "$__EGL_VENDOR_LIBRARY_FILENAMES" ] ||
      export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
  fi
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
