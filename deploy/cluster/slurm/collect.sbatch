#!/usr/bin/env bash
# step 1 of a cluster run: the play shards of the paper config (the CURVE keys are made by
# learner.sbatch, the first job that talks over the network).
#SBATCH --job-name=mcil-collect
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --exclusive
#SBATCH --time=24:00:00
#SBATCH --output=mcil-collect-%j.out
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

mkdir -p "$MCIL_RUN" "$(dirname "$MCIL_PLAY")"

# a finished collection is kept: the marker is written only after collect succeeded.
if [ -f "$MCIL_PLAY/.mcil-collect-done" ]; then
  mcil_log "play shards in $MCIL_PLAY are complete; skipping collect"
  exit 0
fi
actors="${MCIL_ACTORS:-${SLURM_CPUS_ON_NODE:-32}}"
read -ra extra <<<"${MCIL_COLLECT_ARGS:-}"   # extra flags, e.g. --hours 1
srun --ntasks=1 --cpus-per-task="${SLURM_CPUS_ON_NODE:-1}" \
  "$MCIL_BIN" collect --config "$MCIL_CONFIG" --out "$MCIL_PLAY" --actors "$actors" "${extra[@]}"
touch "$MCIL_PLAY/.mcil-collect-done"
