#!/usr/bin/env bash
# Every GPU benchmark of docs/BENCHMARKS.md, in stages that each fit one 10-minute device call.
#
#   bash experiments/gpu_benchmarks.sh wbc     # bench_wbc.py: raw env + PPO, ours vs the anchor
#   bash experiments/gpu_benchmarks.sh rest    # bench_env.py, bench_skill.py, bench_render.py
#
# Expects the wheels of the GPU machine's missing packages in .whl/ and, for EGL rendering, the
# glvnd .debs in .gl/ (docs/BENCHMARKS.md says how to fetch both). Each benchmark runs under its
# own time limit and tees its log to $OUT (default runs/bench), so one that overruns still leaves
# the numbers it printed; JSON results land in $OUT as well.
set -uo pipefail
stage=${1:?usage: gpu_benchmarks.sh wbc|rest}
OUT=${OUT:-runs/bench}
export OUT PYTHONUNBUFFERED=1 MUJOCO_GL=disabled
mkdir -p "$OUT"

if [ -d .whl ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site \
    .whl/*.whl || exit 1
  export PYTHONPATH=/tmp/site:$PWD
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv >"$OUT/gpu.txt" 2>&1
git rev-parse HEAD >>"$OUT/gpu.txt" 2>/dev/null

case "$stage" in
  wbc)
    timeout 570 python3 experiments/bench_wbc.py --json --env-counts "${ENV_COUNTS:-8192}" \
      2>&1 | tee "$OUT/bench_wbc.log"
    ;;
  rest)
    timeout "${SKILL_S:-300}" python3 experiments/bench_skill.py --json \
      2>&1 | tee "$OUT/bench_skill.log"
    if [ -d .gl ]; then
      for f in .gl/*.deb; do dpkg -x "$f" /; done
      ldconfig
      export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/share/glvnd/egl_vendor.d/10_nvidia.json
      [ -f "$__EGL_VENDOR_LIBRARY_FILENAMES" ] ||
        export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
    fi
    MUJOCO_GL=egl timeout "${RENDER_S:-90}" python3 experiments/bench_render.py --json \
      2>&1 | tee "$OUT/bench_render.log"
    timeout "${ENV_S:-150}" python3 experiments/bench_env.py --num-envs "${ENV_COUNTS:-4096}" \
      --steps 100 2>&1 | tee "$OUT/bench_env.log"
    ;;
  *)
    echo "unknown stage $stage (wbc|rest)" >&2
    exit 2
    ;;
esac
