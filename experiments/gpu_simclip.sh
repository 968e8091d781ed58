#!/usr/bin/env bash
# Sim CLIP on one GPU in one device call: the `full` preset (render with EGL, train) and its eval.
#
#   OUT=... bash experiments/gpu_simclip.sh                 # full preset (<= 10 min)
#   PRESET=smoke OUT=... bash experiments/gpu_simclip.sh    # a quick check of the machine
#
# Needs the wheels of .whl/ (mujoco, tyro, tensorboardx, rich, regex, pyopengl, ...; installed by
# device_setup.sh) and, where the image has no EGL, the glvnd .debs in .gl/ (as gpu_benchmarks.sh
# `render`). The corpus is rendered under /tmp (gigabytes, never fetched). The device returns at
# most 8 files of 16 MiB, so $OUT gets: summary.json (exit codes), eval.json and EVAL.md, the
# weights split in 15 MiB parts (`cat clip_sim.msgpack.part-* > clip_sim.msgpack`) and
# simclip.tar.gz (clip-sim/ without the weights: config, command, eval, maps; run/: metrics,
# loss plot, tensorboard; the logs). Unpack into checkpoints/ with the weights beside.
set -uo pipefail
OUT=${OUT:-runs/simclip-gpu}
PRESET=${PRESET:-full}
export OUT PYTHONUNBUFFERED=1 MUJOCO_GL=egl PYOPENGL_PLATFORM=egl
mkdir -p "$OUT"
source experiments/device_setup.sh
nvidia_egl
RUNS=/tmp/simclip-runs
WORK=/tmp/simclip-out
rm -rf "$RUNS" "$WORK"
mkdir -p "$WORK/run"
timeout "${TRAIN_S:-340}" python3 experiments/train_simclip.py --preset "$PRESET" \
  --runs-dir "$RUNS" --out "$WORK/clip-sim" 2>&1 | tee "$WORK/train.log"
train_rc=${PIPESTATUS[0]}
run=$(ls -d "$RUNS"/*/ 2>/dev/null | head -1)
if [ -n "$run" ]; then
  for f in config.json metrics.jsonl loss.png summary.json tb; do
    [ -e "$run/$f" ] && cp -r "$run/$f" "$WORK/run/"
  done
fi
eval_rc=skipped
if [ "$train_rc" = 0 ] && [ "${EVAL_S:-220}" != 0 ]; then  # EVAL_S=0: eval later (on CPU)
  timeout "${EVAL_S:-220}" python3 experiments/eval_simclip.py --preset "$PRESET" \
    --checkpoint "$WORK/clip-sim" --heldout-dir "${run}corpus/heldout" 2>&1 | tee "$WORK/eval.log"
  eval_rc=${PIPESTATUS[0]}
  cp "$WORK/clip-sim/eval.json" "$WORK/clip-sim/EVAL.md" "$OUT/" 2>/dev/null
fi
if [ -f "$WORK/clip-sim/clip_sim.msgpack" ]; then
  split -b 15m "$WORK/clip-sim/clip_sim.msgpack" "$OUT/clip_sim.msgpack.part-"
  rm "$WORK/clip-sim/clip_sim.msgpack"
fi
tar -czf "$OUT/simclip.tar.gz" -C "$WORK" .
printf '{"preset": "%s", "train_rc": %s, "eval_rc": "%s"}\n' "$PRESET" "$train_rc" "$eval_rc" \
  >"$OUT/summary.json"
cat "$OUT/summary.json"
