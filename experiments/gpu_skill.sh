#!/usr/bin/env bash
# Learned skills on one GPU machine, in phases that may span consecutive device calls (the work
# folder stays on a warm machine): collect demonstrations with the machine's CPU cores (EGL
# rendering), train on the GPU, evaluate closed loop in parallel seed shards.
#
#   PHASES=collect,train TASKS="ground_grasp tabletop_grasp" WORKERS="9 5" \
#     RUNS="ground_grasp:paper:default tabletop_grasp:paper:default" OUT=... bash experiments/gpu_skill.sh
#   PHASES=eval EVALS="ground_grasp:paper checkpoints/skills/ground_grasp" OUT=... bash experiments/gpu_skill.sh
#
# Phases (comma-separated PHASES):
#   collect  TASKS (space-separated) with WORKERS processes each (space-separated, one per task),
#            each collecting `--only-success` I.D. episodes for COLLECT_MIN minutes (seeds 1000 +
#            worker * 1000, never the evaluation's 100000+); merged into $WORK/<task>/demos.
#            ONLY_SUCCESS=0 keeps failed episodes too (end-head negatives; training caps their
#            share of a batch, `--train.max-failed-share`). COLLECT_ARGS adds flags to every
#            worker, e.g. COLLECT_ARGS="--pause-before-close 0.5".
#   train    RUNS: `task:name:preset` each, trained at once on the one GPU (TRAIN_ARGS_<name>
#            adds flags, e.g. TRAIN_ARGS_paper="--act.dtype bfloat16"), each for TRAIN_MIN minutes
#            of training loop (`--train.max-minutes`); run folder $WORK/<task>/runs/<name>.
#            RESUME=1 continues each run of an earlier call (`--resume`) for TRAIN_MIN more.
#   eval     EVALS: `task:name` (a run of the train phase) or a skill folder (e.g.
#            checkpoints/skills/ground_grasp); each split (id, ood) of EVAL_EPISODES episodes is cut
#            into EVAL_SHARDS seed ranges run as parallel processes, then merged
#            (`python -m skills.eval.merge`). EVAL_SPLITS="id" runs one split only.
# $OUT gets summary.json (phase exit codes and wall times) and results.tar.gz (collection
# summaries, training configs, metrics, loss plots and logs, eval.json / EVAL.md / contact sheets);
# demonstrations, features and checkpoints stay on the machine (a paper-sized policy is 161 MB).
#
# Needs the wheels of .whl_clip/ and the glvnd .debs of .gl/, both carried
# (`bash experiments/device_wheels.sh` builds them).
set -uo pipefail
OUT=${OUT:-runs/skill-gpu}
PHASES=${PHASES:-collect,train,eval}
TASKS=${TASKS:-ground_grasp}
WORKERS=${WORKERS:-14}
COLLECT_MIN=${COLLECT_MIN:-3.5}
RUNS=${RUNS:-ground_grasp:paper:default}
TRAIN_MIN=${TRAIN_MIN:-4}
EVALS=${EVALS:-ground_grasp:paper}
EVAL_EPISODES=${EVAL_EPISODES:-20}
EVAL_SHARDS=${EVAL_SHARDS:-4}
EVAL_S=${EVAL_S:-300}
EVAL_SPLITS=${EVAL_SPLITS:-id ood}
WORK=${WORK:-/tmp/skill-work}
export OUT PYTHONUNBUFFERED=1 MUJOCO_GL=egl PYOPENGL_PLATFORM=egl
mkdir -p "$OUT" "$WORK/results"
source experiments/device_setup.sh
nvidia_egl
T0=$(date +%s)
declare -A RC WALL
has() { [[ ",$PHASES," == *",$1,"* ]]; }
elapsed() { echo $(($(date +%s) - $1)); }

if has collect; then
  t=$(date +%s)
  read -r -a tasks <<<"$TASKS"
  read -r -a workers <<<"$WORKERS"
  only_success=--only-success
  [ "${ONLY_SUCCESS:-1}" = 0 ] && only_success=
  for i in "${!tasks[@]}"; do
    task=${tasks[$i]}
    rm -rf "$WORK/$task/parts" "$WORK/$task/demos" && mkdir -p "$WORK/$task/parts"
    for w in $(seq 0 $((${workers[$i]:-${workers[0]}} - 1))); do
      JAX_PLATFORMS=cpu timeout $(python3 -c "print(int($COLLECT_MIN * 60 + 120))") \
        python3 experiments/collect_demos.py --task "$task" --episodes 1000 --split id \
        $only_success ${COLLECT_ARGS:-} --image-size 128 --seed $((1000 + w * 1000)) \
        --max-minutes "$COLLECT_MIN" \
        --out "$WORK/$task/parts/$w" --no-progress >"$WORK/$task/parts/collect_$w.log" 2>&1 &
    done
  done
  sleep 60  # fail fast: workers that died at start (no EGL, a bad wheel) end the call here
  if ! pgrep -f collect_demos.py >/dev/null && ! ls "$WORK"/*/parts/*/summary.json >/dev/null 2>&1; then
    tail -n 20 "$WORK"/*/parts/collect_0.log
    echo '{"phase": "collect", "error": "every collection worker exited in its first minute"}' |
      tee "$OUT/summary.json"
    exit 1
  fi
  wait
  for task in "${tasks[@]}"; do
    python3 - "$WORK/$task" "$WORK/results/collect_$task.json" <<'EOF'
import json, pathlib, sys
work, out = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
demos = work / "demos"
demos.mkdir()
n, runs, wins, frames, mb, walls = 0, 0, 0, 0, 0.0, []
for part in sorted((work / "parts").iterdir(), key=lambda p: p.name):
    if not part.is_dir():
        continue
    s = json.loads((part / "summary.json").read_text()) if (part / "summary.json").is_file() else {}
    runs += s.get("episodes_run", 0)
    wins += s.get("expert_successes", 0)
    frames += s.get("frames", 0)
    mb += s.get("disk_mb", 0.0)
    walls.append(s.get("wall_s", 0.0))
    for ep in sorted(part.glob("episode_*.hdf5"), key=lambda p: int(p.stem.split("_")[1])):
        ep.rename(demos / f"episode_{n}.hdf5")
        n += 1
info = {"task": work.name, "episodes_written": n, "episodes_run": runs, "expert_successes": wins,
        "frames": frames, "disk_mb": round(mb, 1), "workers": len(walls),
        "worker_wall_s_max": max(walls, default=0.0)}
out.write_text(json.dumps(info))
print("collected", info)
EOF
  done
  RC[collect]=0
  WALL[collect]=$(elapsed "$t")
fi

if has train; then
  t=$(date +%s)
  read -r -a runs <<<"$RUNS"
  frac=${TRAIN_MEM_FRACTION:-$(python3 -c "print(round(0.9 / ${#runs[@]}, 2))")}
  pids=()
  for spec in "${runs[@]}"; do
    IFS=: read -r task name preset <<<"$spec"
    extra_var="TRAIN_ARGS_$name"
    if [ "${RESUME:-0}" = 1 ]; then  # the run folder keeps its config; only the budget is new
      args=(--resume "$WORK/$task/runs/$name" --preset "$preset")
    else
      rm -rf "$WORK/$task/runs/$name.tmp" && mkdir -p "$WORK/$task/runs/$name.tmp"
      # shellcheck disable=SC2206
      args=(--preset "$preset" --data "$WORK/$task/demos" --runs-dir "$WORK/$task/runs/$name.tmp"
        --cache-dir "$WORK/cache" --name "$name" ${!extra_var:-})
    fi
    XLA_PYTHON_CLIENT_MEM_FRACTION=$frac timeout $(python3 -c "print(int($TRAIN_MIN * 60 + 240))") \
      python3 experiments/train_skill.py "${args[@]}" --quiet --train.max-minutes "$TRAIN_MIN" \
      >>"$WORK/results/train_${task}_$name.log" 2>&1 &
    pids+=($!)
  done
  rc=0
  for p in "${pids[@]}"; do wait "$p" || rc=$?; done
  for spec in "${runs[@]}"; do
    IFS=: read -r task name preset <<<"$spec"
    run=$(ls -d "$WORK/$task/runs/$name.tmp"/*/ 2>/dev/null | head -1)
    if [ "${RESUME:-0}" != 1 ] && [ -n "$run" ]; then
      rm -rf "$WORK/$task/runs/$name" && mv "$run" "$WORK/$task/runs/$name"
    fi
    if [ -d "$WORK/$task/runs/$name" ]; then
      mkdir -p "$WORK/results/run_${task}_$name"
      cp "$WORK/$task/runs/$name"/{config.json,metrics.jsonl,loss.png} \
        "$WORK/results/run_${task}_$name/" 2>/dev/null
    fi
  done
  RC[train]=$rc
  WALL[train]=$(elapsed "$t")
fi

# eval_target SPEC: sets `run` (the folder to evaluate) and `label` (its results name) for an
# EVALS entry, `task:name` (a run of the train phase) or a skill folder.
eval_target() {
  if [[ "$1" == *:* ]]; then
    IFS=: read -r task name <<<"$1"
    run="$WORK/$task/runs/$name" label="${task}_$name"
  else
    run=$1 label=$(basename "$1")_shipped
  fi
}

if has eval; then
  t=$(date +%s)
  per=$(((EVAL_EPISODES + EVAL_SHARDS - 1) / EVAL_SHARDS))
  rm -rf "$WORK/eval" && mkdir -p "$WORK/eval"
  pids=()
  for spec in $EVALS; do
    eval_target "$spec"
    for split in $EVAL_SPLITS; do
      for s in $(seq 0 $((EVAL_SHARDS - 1))); do
        n=$((EVAL_EPISODES - s * per < per ? EVAL_EPISODES - s * per : per))
        [ "$n" -gt 0 ] || continue
        vids=0 sheet=0
        [ "$s" = 0 ] && vids=${EVAL_VIDEOS:-1} sheet=4  # EVAL_VIDEOS=0 where imageio lacks ffmpeg
        XLA_PYTHON_CLIENT_PREALLOCATE=false timeout "$EVAL_S" python3 experiments/eval_skill.py \
          "$run" --split "$split" --episodes "$n" --seed $((100000 + s * per)) --videos "$vids" \
          --sheet-episodes "$sheet" --no-progress --out "$WORK/eval/$label/$split-$s" \
          >"$WORK/eval/$label.$split-$s.log" 2>&1 &
        pids+=($!)
      done
    done
  done
  rc=0
  for p in "${pids[@]}"; do wait "$p" || rc=$?; done
  for spec in $EVALS; do
    eval_target "$spec"
    dest="$WORK/results/eval_$label"
    mkdir -p "$dest"
    python3 -m skills.eval.merge "$dest" "$WORK/eval/$label"/*-*/eval.json >"$dest/merge.log" 2>&1
    cp "$WORK/eval/$label"/*-0/contact_sheet_*.png "$dest/" 2>/dev/null
    tail -n 3 "$WORK/eval/$label".*-0.log >"$dest/shard0.log" 2>/dev/null
    cat "$dest/merge.log"
  done
  RC[eval]=$rc
  WALL[eval]=$(elapsed "$t")
fi

tar -czf "$OUT/results.tar.gz" -C "$WORK" results
python3 - "$OUT/summary.json" "$PHASES" "$(elapsed "$T0")" \
  "${RC[collect]:-}" "${WALL[collect]:-}" "${RC[train]:-}" "${WALL[train]:-}" \
  "${RC[eval]:-}" "${WALL[eval]:-}" <<'EOF'
import json, sys
out, phases, wall = sys.argv[1], sys.argv[2], int(sys.argv[3])
vals = sys.argv[4:]
doc = {"phases": phases, "wall_s": wall}
for i, ph in enumerate(("collect", "train", "eval")):
    rc, w = vals[2 * i], vals[2 * i + 1]
    if rc != "":
        doc[ph] = {"rc": int(rc), "wall_s": int(w)}
open(out, "w").write(json.dumps(doc))
print(json.dumps(doc))
EOF
