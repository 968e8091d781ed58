#!/usr/bin/env bash
# Issue 29 in one device call on a machine of several GPUs (status must lend one, e.g.
# nvidia-h100-x2 / -x4 / -x8): WBC PPO env-steps/s on 1, 2, 4, ... GPUs, weak scaling at
# ENVS_PER_GPU envs per GPU and strong scaling at STRONG_ENVS in total (experiments/scaling.py),
# with a jax.profiler trace of each run packed for the all-reduce / host-sync question.
# Writes $OUT/scaling.json, $OUT/scaling.log, $OUT/traces.tar.gz (under 16 MiB or left out).
#
#   OUT=... bash experiments/gpu_scaling.sh
#   ENVS_PER_GPU=8192 STRONG_ENVS=16384 ITERS=8 OUT=... bash experiments/gpu_scaling.sh
#
# Needs the wheels of .whl/ (mujoco, mujoco-mjx, tyro + deps), carried.
set -uo pipefail
OUT=${OUT:-runs/scaling}
export OUT PYTHONUNBUFFERED=1 MUJOCO_GL=disabled
mkdir -p "$OUT"
source experiments/device_setup.sh
nvidia-smi topo -m >"$OUT/topology.txt" 2>&1
timeout "${RUN_S:-540}" python3 experiments/scaling.py --envs-per-device "${ENVS_PER_GPU:-4096}" \
  --strong-envs "${STRONG_ENVS:-8192}" --iters "${ITERS:-5}" --profile /tmp/scaling-traces \
  --out "$OUT/scaling.json" 2>&1 | tee "$OUT/scaling.log"
tar -czf "$OUT/traces.tar.gz" -C /tmp scaling-traces 2>/dev/null
[ "$(stat -c %s "$OUT/traces.tar.gz" 2>/dev/null || echo 0)" -lt 16000000 ] || rm -f "$OUT/traces.tar.gz"
cat "$OUT/scaling.json" 2>/dev/null | tail -20
