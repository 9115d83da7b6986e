#!/usr/bin/env bash
# step 2: hindsight instructions for a share of the play windows (after collect succeeded).
#SBATCH --job-name=mcil-annotate
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=4
#SBATCH --time=04:00:00
#SBATCH --output=mcil-annotate-%j.out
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

[ -f "$MCIL_PLAY/.mcil-collect-done" ] || mcil_die "no finished collection in $MCIL_PLAY (run collect.sbatch first)"
if [ -s "$MCIL_ANNOTATIONS" ]; then
  mcil_log "$MCIL_ANNOTATIONS exists; skipping annotate (delete it to redo)"
  exit 0
fi
mkdir -p "$(dirname "$MCIL_ANNOTATIONS")"
read -ra extra <<<"${MCIL_ANNOTATE_ARGS:-}"   # extra flags, e.g. --hours 1
srun --ntasks=1 "$MCIL_BIN" annotate --config "$MCIL_CONFIG" --play "$MCIL_PLAY" --out "$MCIL_ANNOTATIONS" "${extra[@]}"
