#!/usr/bin/env bash
# Sim CLIP on one GPU in one device call: the `full` preset (render with EGL, train) and its eval.
#
#   OUT=... bash experiments/gpu_simclip.sh            # full preset (<= 10 min)
#   PRESET=smoke OUT=... bash experiments/gpu_simclip.sh   # a quick check of the machine
#
# Needs the wheels of .whl/ (mujoco, tyro, tensorboardx, ...; installed by device_setup.sh) and,
# where the image has no EGL, the glvnd .debs in .gl/ (as gpu_benchmarks.sh `render`). The corpus
# is rendered under /tmp (gigabytes, never fetched); $OUT gets the weights and their config
# (clip-sim/), the eval (clip-sim/eval.json, EVAL.md, maps.png), the run's metrics, loss plot and
# tensorboard files (run/), the logs and a summary.json of both stages.
set -uo pipefail
OUT=${OUT:-runs/simclip-gpu}
PRESET=${PRESET:-full}
export OUT PYTHONUNBUFFERED=1 MUJOCO_GL=egl PYOPENGL_PLATFORM=egl
mkdir -p "$OUT"
source experiments/device_setup.sh
if [ -d .gl ]; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
  export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/share/glvnd/egl_vendor.d/10_nvidia.json
  [ -f "$__EGL_VENDOR_LIBRARY_FILENAMES" ] ||
    export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
fi
RUNS=/tmp/simclip-runs
rm -rf "$RUNS"
timeout "${TRAIN_S:-450}" python3 experiments/train_simclip.py --preset "$PRESET" \
  --runs-dir "$RUNS" --out "$OUT/clip-sim" 2>&1 | tee "$OUT/train.log"
train_rc=${PIPESTATUS[0]}
run=$(ls -d "$RUNS"/*/ 2>/dev/null | head -1)
if [ -n "$run" ]; then
  mkdir -p "$OUT/run"
  cp -r "$run"/config.json "$run"/metrics.jsonl "$run"/tb "$OUT/run/" 2>/dev/null
  cp "$run"/loss.png "$run"/summary.json "$OUT/run/" 2>/dev/null
fi
eval_rc=skipped
if [ "$train_rc" = 0 ]; then
  timeout "${EVAL_S:-120}" python3 experiments/eval_simclip.py --preset "$PRESET" \
    --checkpoint "$OUT/clip-sim" --heldout-dir "${run}corpus/heldout" 2>&1 | tee "$OUT/eval.log"
  eval_rc=${PIPESTATUS[0]}
fi
printf '{"preset": "%s", "train_rc": %s, "eval_rc": "%s"}\n' "$PRESET" "$train_rc" "$eval_rc" \
  >"$OUT/summary.json"
cat "$OUT/summary.json"
