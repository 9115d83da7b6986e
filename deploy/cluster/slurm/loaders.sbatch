#!/usr/bin/env bash
# loaders: N processes that stream relabeled play + language batches to the learner ranks.
# submit after the learner job has started (submit.sh: --dependency=after:<learner>); waits for
# the learner's endpoints file, stops when the learner job is over, restarts its step when the
# learner was requeued onto other nodes. loader k feeds learner rank k mod R (see loader-task.sh).
#SBATCH --job-name=mcil-loaders
#SBATCH --nodes=2
#SBATCH --ntasks=16
#SBATCH --cpus-per-task=4
#SBATCH --time=48:00:00
#SBATCH --output=mcil-loaders-%j.out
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

: "${SLURM_NTASKS:?run inside an allocation (sbatch loaders.sbatch)}"
[ -d "$MCIL_PLAY" ] || mcil_die "no play shards at $MCIL_PLAY"
[ -s "$MCIL_ANNOTATIONS" ] || mcil_die "no annotations at $MCIL_ANNOTATIONS (run annotate.sbatch)"
# the learner job makes the keys before it writes its endpoints: wait for those, then check
mcil_load_endpoints
mcil_check_keys loader
# the loaders' ids: MCIL_LOADER_BASE + task id, so that a second loaders job takes other ids.
export MCIL_LOADER_BASE="${MCIL_LOADER_BASE:-0}"
mcil_follow_learner srun --ntasks="$SLURM_NTASKS" --kill-on-bad-exit=0 "$MCIL_CLUSTER_DIR/loader-task.sh"
