#!/usr/bin/env bash
# live evaluators: take the newest parameters from learner rank 0's publisher, run Multi-18 and
# Chain-2/3/4, stream results to the dashboard and append to $MCIL_RUN/results.jsonl.
# one task per node, each running MCIL_EVALUATORS evaluator processes (default eval.evaluators).
# started, stopped and restarted with the learner job like loaders.sbatch.
#SBATCH --job-name=mcil-eval
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --time=48:00:00
#SBATCH --output=mcil-eval-%j.out
set -euo pipefail
# find common.sh: sbatch runs a spooled copy of this script, so look in MCIL_CLUSTER_DIR
# (submit.sh sets it) or the directory sbatch was called from.
for d in "${MCIL_CLUSTER_DIR:-}" "${SLURM_SUBMIT_DIR:-.}" "${SLURM_SUBMIT_DIR:-.}/deploy/cluster/slurm"; do
  if [ -n "$d" ] && [ -f "$d/common.sh" ]; then MCIL_CLUSTER_DIR="$(cd "$d" && pwd)"; break; fi
done
[ -f "${MCIL_CLUSTER_DIR:-}/common.sh" ] || { echo "mcil-slurm: error: cannot find common.sh; set MCIL_CLUSTER_DIR=<repo>/deploy/cluster/slurm" >&2; exit 1; }
export MCIL_CLUSTER_DIR
# shellcheck source=common.sh
source "$MCIL_CLUSTER_DIR/common.sh"

: "${SLURM_NTASKS:?run inside an allocation (sbatch evaluators.sbatch)}"
# the learner job makes the keys before it writes its endpoints: wait for those, then check
mcil_load_endpoints
mcil_check_keys evaluator
mcil_follow_learner srun --ntasks="$SLURM_NTASKS" --kill-on-bad-exit=0 "$MCIL_CLUSTER_DIR/eval-task.sh"
