#!/usr/bin/env bash
# one loader (run by srun in loaders.sbatch). loader k connects to learner rank r = k mod R only
# (net.learner_ranks=1, net.batch_endpoint = rank r's endpoint): the config names one base host
# for all rank endpoints, and ranks live on different hosts. a loader that fails is restarted.
set -euo pipefail
# shellcheck source=common.sh
source "$MCIL_CLUSTER_DIR/common.sh"
# shellcheck disable=SC1090
source "$MCIL_ENDPOINTS"
k=$(( ${MCIL_LOADER_BASE:-0} + ${SLURM_PROCID:?not a Slurm task (SLURM_PROCID unset)} ))
read -ra endpoints <<<"${MCIL_BATCH_ENDPOINTS:?no MCIL_BATCH_ENDPOINTS in $MCIL_ENDPOINTS}"
r=$(( k % ${#endpoints[@]} ))
mcil_curve_sets
read -ra extra <<<"${MCIL_LOADER_ARGS:-}"
cmd=("$MCIL_BIN" loader --loader-id "$k" --config "$MCIL_CONFIG" "${MCIL_SETS[@]}"
  --set "replay.play_dir=$MCIL_PLAY" --set "replay.annotations=$MCIL_ANNOTATIONS"
  --set "net.learner_ranks=1" --set "net.batch_endpoint=${endpoints[r]}" "${extra[@]}")

mcil_run_restarting "loader $k" "${cmd[@]}"
