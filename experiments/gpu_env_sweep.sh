#!/usr/bin/env bash
# Issue 27's physics-settings sweep on one GPU: raw env steps/s of the whole-body env for each
# solver setting (Newton iterations / line-search iterations), control substeps (sim_dt), the
# physics alone, and the env-count scaling, one JSON line per point in $OUT/bench_env.jsonl.
#
#   bash experiments/gpu_env_sweep.sh solver     # 4 solver pairs + 2 substep counts + physics only
#   bash experiments/gpu_env_sweep.sh scaling    # 1024 ... 32768 envs at the training settings
#
# Each point runs under its own time limit (POINT_S), so one that overruns leaves the others.
# PAIRS (iterations,line-search pairs), DTS (physics timesteps) and PHYSICS_ONLY=0 pick the
# solver stage's points, to split it over device calls that each stay under their limit.
set -uo pipefail
OUT=${OUT:-runs/bench}
export OUT PYTHONUNBUFFERED=1 MUJOCO_GL=disabled
mkdir -p "$OUT"
source experiments/device_setup.sh
N=${NUM_ENVS:-8192}
point() { timeout "${POINT_S:-150}" python3 experiments/bench_env.py --steps 50 --repeats 3 "$@" 2>&1 | tee -a "$OUT/sweep.log"; }
for stage in "$@"; do
  case "$stage" in
  solver)
    for pair in ${PAIRS-4,8 1,5 2,4 3,6}; do
      point --num-envs "$N" --iterations "${pair%,*}" --ls-iterations "${pair#*,}"
    done
    for dt in ${DTS-0.004 0.01}; do point --num-envs "$N" --sim-dt "$dt"; done
    [ "${PHYSICS_ONLY:-1}" = 1 ] && point --num-envs "$N" --physics-only
    ;;
  scaling) point --num-envs 1024,4096,16384,32768 ;;
  *) echo "unknown stage $stage (solver|scaling)" >&2; exit 2 ;;
  esac
done
