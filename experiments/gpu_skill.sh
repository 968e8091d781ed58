#!/usr/bin/env bash
# One learned skill end to end on a GPU machine in one device call: collect demonstrations in
# parallel processes (the machine's CPU cores, EGL rendering), merge, cache sim-CLIP features and
# train on the GPU, evaluate closed loop. Writes to $OUT: summary.json, collect.json, train.json,
# eval.json, EVAL.md, contact sheets, and skill.tar.gz (the checkpoint, config and logs; the
# demonstrations stay on the machine).
#
#   TASK=tabletop_grasp OUT=... bash experiments/gpu_skill.sh
#   TASK=button_press WORKERS=14 EPISODES=5 STEPS=20000 PRESET=cpu OUT=... bash experiments/gpu_skill.sh
#
# Needs the wheels of .whl_clip/ (mujoco, tyro + deps, tensorboardx, PyOpenGL) and the glvnd
# .debs in .gl/ (DEVELOPERS.md), both carried.
set -uo pipefail
OUT=${OUT:-runs/skill-gpu}
TASK=${TASK:-tabletop_grasp}
WORKERS=${WORKERS:-14}          # collection processes
EPISODES=${EPISODES:-5}         # episodes per process (only successes are kept)
PRESET=${PRESET:-cpu}           # train_skill preset (its policy; steps from STEPS)
STEPS=${STEPS:-8000}
EVAL_EPISODES=${EVAL_EPISODES:-20}
export OUT PYTHONUNBUFFERED=1 MUJOCO_GL=egl PYOPENGL_PLATFORM=egl
mkdir -p "$OUT"
source experiments/device_setup.sh
nvidia_egl
WORK=/tmp/skill-work
rm -rf "$WORK" && mkdir -p "$WORK/parts"
t0=$(date +%s)
for w in $(seq 0 $((WORKERS - 1))); do
  CUDA_VISIBLE_DEVICES= timeout "${COLLECT_S:-240}" python3 experiments/collect_demos.py \
    --task "$TASK" --episodes "$EPISODES" --split id --only-success --image-size 128 \
    --seed $((1000 + w * EPISODES)) --out "$WORK/parts/$w" --controller wbc --no-progress \
    >"$WORK/parts/collect_$w.log" 2>&1 &
done
wait
python3 - "$WORK" "$OUT" "$t0" <<'EOF'
import json, pathlib, sys, time
work, out, t0 = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]), float(sys.argv[3])
demos = work / "demos"
demos.mkdir()
n, runs, wins = 0, 0, 0
for part in sorted((work / "parts").iterdir(), key=lambda p: p.name):
    if not part.is_dir():
        continue
    s = json.loads((part / "summary.json").read_text()) if (part / "summary.json").is_file() else {}
    runs += s.get("episodes_run", 0)
    wins += s.get("expert_successes", 0)
    for ep in sorted(part.glob("episode_*.hdf5"), key=lambda p: int(p.stem.split("_")[1])):
        ep.rename(demos / f"episode_{n}.hdf5")
        n += 1
info = {"episodes_written": n, "episodes_run": runs, "expert_successes": wins,
        "wall_s": round(time.time() - t0, 1)}
(out / "collect.json").write_text(json.dumps(info))
print("collected", info)
EOF
timeout "${TRAIN_S:-240}" python3 experiments/train_skill.py --preset "$PRESET" --data "$WORK/demos" \
  --train.steps "$STEPS" --runs-dir "$WORK/runs" --cache-dir "$WORK/cache" --name "$TASK" --quiet \
  >"$WORK/train.log" 2>&1
train_rc=$?
tail -1 "$WORK/train.log" >"$OUT/train.json"
run=$(ls -d "$WORK"/runs/*/ 2>/dev/null | head -1)
eval_rc=skipped
if [ "$train_rc" = 0 ] && [ -n "$run" ]; then
  timeout "${EVAL_S:-200}" python3 experiments/eval_skill.py "$run" --task "$TASK" --split id \
    --episodes "$EVAL_EPISODES" --no-progress --out "$WORK/eval" >"$WORK/eval.log" 2>&1
  eval_rc=$?
  cp "$WORK"/eval/eval.json "$WORK"/eval/EVAL.md "$WORK"/eval/contact_sheet_*.png "$OUT/" 2>/dev/null
fi
tar -czf "$OUT/skill.tar.gz" -C "$WORK" runs train.log eval.log parts/collect_0.log \
  --exclude=feature_cache 2>/dev/null
printf '{"task": "%s", "train_rc": %s, "eval_rc": "%s", "wall_s": %s}\n' "$TASK" "$train_rc" \
  "$eval_rc" $(($(date +%s) - t0)) >"$OUT/summary.json"
cat "$OUT/summary.json"
