#!/usr/bin/env bash
# One device call: train (or fine-tune) a WBC, evaluate it with the tabletop grasp's hand pose,
# and pack what should come back, so a contested GPU is used in a single call.
#
#   NAME=wbc-ft MINUTES=5 bash experiments/gpu_wbc_run.sh --init-from checkpoints/wbc \
#       --task.reward.ee-still -20
#   NAME=wbc-new MINUTES=7.5 bash experiments/gpu_wbc_run.sh --task.reward.ee-still -20 \
#       --task.command.top-down-prob 0.3 --task.command.gripper-close-prob 0.5 \
#       --task.randomization.ee-force-max 20
#
# Arguments go to experiments/train_wbc.py after `--preset $PRESET --max-minutes $MINUTES
# --ppo.eval-interval 0 --no-video --no-progress --name $NAME` (any TrainWBCConfig flag). Then
# experiments/eval_wbc.py runs the table-height grid with the gripper top-down (whole_body; the
# tabletop grasp's hand pose, docs/BENCHMARKS.md). $OUT (default runs/gpu_out) receives six
# files, within what the device returns (8 files):
#   gpu.txt          card, driver, commit
#   train.log        the training log
#   ckpt.tgz         the last checkpoint's policy + meta (untar into the run folder)
#   run.tgz          the run folder without checkpoints/ and tb/ (config, metrics, plots)
#   eval_top_down.json, eval_top_down.md
# Budget for a 10-minute call: about 90 s of start-up and compilation + MINUTES + 2 min of eval.
# Wheels: .whl/ as for experiments/gpu_benchmarks.sh (mujoco, mujoco-mjx, brax, tyro, rich and
# their pure-Python needs); carry it with the call (experiments/device_setup.sh installs it).
# For a CPU check of the plumbing:
#   WHEELS=none PRESET=smoke MINUTES=0.3 EVAL_EXTRA="--preset smoke" NAME=plumbing \
#       bash experiments/gpu_wbc_run.sh
set -uo pipefail
NAME=${NAME:?set NAME, the run name}
MINUTES=${MINUTES:-5}
PRESET=${PRESET:-full}
OUT=${OUT:-runs/gpu_out}
export OUT PYTHONUNBUFFERED=1 MUJOCO_GL=${MUJOCO_GL:-disabled}
mkdir -p "$OUT"

source experiments/device_setup.sh  # the carried wheels; card and commit into gpu.txt

# The trainer stops itself at MINUTES; the timeout only guards against a hang.
limit=$(python3 -c "print(int(${MINUTES} * 60 + 240))")
timeout "$limit" python3 experiments/train_wbc.py --preset "$PRESET" --max-minutes "$MINUTES" \
  --ppo.eval-interval 0 --no-video --no-progress --name "$NAME" "$@" 2>&1 | tee "$OUT/train.log"

run=$(ls -d runs/wbc/*-"$NAME" 2>/dev/null | tail -1)
step=$([ -n "$run" ] && ls "$run/checkpoints" 2>/dev/null | sort -n | tail -1)
if [ -z "$step" ]; then
  echo "no checkpoint under runs/wbc/*-$NAME/checkpoints: training failed (see train.log)" >&2
  exit 1
fi
tar czf "$OUT/ckpt.tgz" -C "$run" "checkpoints/$step/policy" "checkpoints/$step/meta" \
  "checkpoints/$step/_CHECKPOINT_METADATA"
tar czf "$OUT/run.tgz" --exclude=tb --exclude=checkpoints -C runs/wbc "$(basename "$run")"
echo "packed $run, checkpoint $step"

eval_dir=$(mktemp -d)
# shellcheck disable=SC2086  # EVAL_EXTRA is a list of flags
timeout "${EVAL_S:-200}" python3 experiments/eval_wbc.py "$run" --modes whole_body \
  --reach-orientation top_down --ee-heights 0.3,0.45,0.6 --envs-per-point 1 --out "$eval_dir" \
  ${EVAL_EXTRA:-} 2>&1 | tail -20
cp "$eval_dir/eval.json" "$OUT/eval_top_down.json" 2>/dev/null &&
  cp "$eval_dir/eval.md" "$OUT/eval_top_down.md" || echo "top-down evaluation did not finish" >&2
