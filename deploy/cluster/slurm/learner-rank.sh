#!/usr/bin/env bash
# one learner rank (run by srun in learner.sbatch): binds its batch socket on its own node.
# mcil adds the rank to the port (net/README.md), so rank r binds tcp://<its address>:BATCH_PORT + r.
# batches come from MCIL_LOADERS `mcil loader` processes (loaders.sbatch), not from in-process.
set -euo pipefail
# shellcheck source=common.sh
source "$MCIL_CLUSTER_DIR/common.sh"
r="${SLURM_PROCID:?not a Slurm task (SLURM_PROCID unset)}"
read -ra hosts <<<"${MCIL_RANK_HOSTS:?learner.sbatch sets MCIL_RANK_HOSTS}"
read -ra addrs <<<"${MCIL_RANK_ADDRS:?learner.sbatch sets MCIL_RANK_ADDRS}"
[ "$r" -lt "${#addrs[@]}" ] || mcil_die "rank $r but only ${#addrs[@]} rank addresses"
# the endpoints file promised rank r on hosts[r]: refuse to bind elsewhere (a non-block layout).
if [ -n "${SLURMD_NODENAME:-}" ] && [ "$SLURMD_NODENAME" != "${hosts[r]}" ]; then
  mcil_die "rank $r runs on $SLURMD_NODENAME, expected ${hosts[r]} (srun --distribution=block)"
fi
mcil_curve_sets
read -ra extra <<<"${MCIL_LEARN_ARGS:-}"   # extra learn flags, e.g. --minutes 600
exec "$MCIL_BIN" learn --config "$MCIL_CONFIG" \
  --play "$MCIL_PLAY" --annotations "$MCIL_ANNOTATIONS" \
  --checkpoint-dir "$MCIL_RUN/ckpt" --resume --threads "${MCIL_THREADS:-0}" \
  --loaders "${MCIL_LOADERS:-16}" \
  "${MCIL_SETS[@]}" \
  --set "net.learner_ranks=${MCIL_LEARNER_RANKS:?}" \
  --set "net.batch_endpoint=tcp://${addrs[r]}:$MCIL_BATCH_PORT" \
  --set "net.params_endpoint=${MCIL_PARAMS_ENDPOINT:?}" \
  --set "net.metrics_endpoint=${MCIL_METRICS_ENDPOINT:?}" \
  "${extra[@]}"
