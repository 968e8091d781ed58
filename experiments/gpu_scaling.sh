#!/usr/bin/env bash
# Issue 29 in one device call on a machine of several GPUs (status must lend one, e.g.
# nvidia-h100-x2 / -x4 / -x8): WBC PPO env-steps/s on 1, 2, 4, ... GPUs, weak scaling at
# ENVS_PER_GPU envs per GPU and strong scaling at STRONG_ENVS in total (experiments/scaling.py),
# with a jax.profiler trace of each run packed for the all-reduce / host-sync question; then
# CLIP-ACT training samples/s (cached features, data parallel: --train.devices n) on the same
# GPUs. Writes $OUT/scaling.json, $OUT/scaling.log, $OUT/skill_scaling.jsonl,
# $OUT/traces.tar.gz (under 16 MiB or left out).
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
# Skill training: the cpu preset's policy on synthetic demos, batch SKILL_BATCH split over n GPUs.
n_gpu=$(nvidia-smi -L | wc -l)
for n in 1 2 4 8; do
  [ "$n" -le "$n_gpu" ] || break
  timeout "${SKILL_S:-120}" python3 experiments/train_skill.py --preset cpu --synthetic \
    --synthetic-episodes 20 --train.steps "${SKILL_STEPS:-400}" --train.log-every 100 \
    --train.val-every 100000 --train.batch-size "${SKILL_BATCH:-256}" --train.devices "$n" \
    --runs-dir /tmp/skill-scaling --data /tmp/skill-scaling/data --cache-dir /tmp/skill-scaling/cache \
    --name "dp$n" --quiet 2>>"$OUT/scaling.log" | tail -1 |
    python3 -c "import json,sys; s=json.load(sys.stdin); print(json.dumps({'devices': $n, 'samples_per_s': s['last']['train/samples_per_s'], 'batch': ${SKILL_BATCH:-256}}))" \
    >>"$OUT/skill_scaling.jsonl"
done
cat "$OUT/scaling.json" "$OUT/skill_scaling.jsonl" 2>/dev/null | tail -24
