#!/usr/bin/env bash
# the learner: R data-parallel MPI ranks (srun --mpi=pmix), one per node by default. rank r binds
# its batch socket on its own node at MCIL_BATCH_PORT + r; rank 0 binds the params publisher. the
# addresses go to $MCIL_RUN/endpoints.env for loaders.sbatch and evaluators.sbatch. optional
# dashboard (MCIL_DASHBOARD=1) on the first node, binding the metrics and results ports there.
# time limit: SIGTERM 5 minutes before the end makes every rank write a final checkpoint; a
# requeued job resumes from the newest good checkpoint (--resume).
#SBATCH --job-name=mcil-learn
#SBATCH --nodes=8
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --time=48:00:00
#SBATCH --signal=TERM@300
#SBATCH --requeue
#SBATCH --output=mcil-learn-%j.out
# the learner is CPU C++ today (OpenMP threads per rank); for accelerator nodes ask for one per
# rank here once the learner uses it, e.g. --gres=gpu:1 with --ntasks-per-node=1.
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

: "${SLURM_NTASKS:?run inside an allocation (sbatch learner.sbatch)}"
ranks="$SLURM_NTASKS"
rpn="$MCIL_RANKS_PER_NODE"
mapfile -t hosts < <(mcil_job_hosts)
[ "${#hosts[@]}" -ge 1 ] || mcil_die "scontrol gave no hosts for $SLURM_JOB_NODELIST"
[ $(( (ranks + rpn - 1) / rpn )) -le "${#hosts[@]}" ] ||
  mcil_die "$ranks ranks at $rpn per node need $(( (ranks + rpn - 1) / rpn )) nodes, the job has ${#hosts[@]}"
mcil_check_ports "$ranks"
# the run's keys (a pair per role), before any rank starts and before the endpoints file that
# loaders and evaluators wait for
mcil_make_keys
if [ "${MCIL_DASHBOARD:-0}" = 1 ]; then mcil_check_keys learner dashboard; else mcil_check_keys learner; fi

# block distribution: rank r runs on node r / rpn (srun --distribution=block below).
rank_hosts=() rank_addrs=() batch_endpoints=()
for ((r = 0; r < ranks; r++)); do
  h="${hosts[r / rpn]}"
  rank_hosts+=("$h")
  rank_addrs+=("$(mcil_addr "$h")")
  batch_endpoints+=("tcp://${rank_addrs[r]}:$((MCIL_BATCH_PORT + r))")
done
head_addr="${rank_addrs[0]}"
dash_addr="${MCIL_DASHBOARD_ADDR:-$head_addr}"   # where the dashboard binds (another host: set this)

mkdir -p "$MCIL_RUN/ckpt"
tmp="$MCIL_ENDPOINTS.tmp.$$"
cat > "$tmp" <<ENDPOINTS
# written by learner.sbatch job $SLURM_JOB_ID; read by loaders.sbatch and evaluators.sbatch
MCIL_ENDPOINTS_JOBID=$SLURM_JOB_ID
MCIL_ENDPOINTS_STAMP=$SLURM_JOB_ID.${SLURM_RESTART_COUNT:-0}
MCIL_LEARNER_RANKS=$ranks
MCIL_RANK_HOSTS="${rank_hosts[*]}"
MCIL_RANK_ADDRS="${rank_addrs[*]}"
MCIL_BATCH_ENDPOINTS="${batch_endpoints[*]}"
MCIL_PARAMS_ENDPOINT=tcp://$head_addr:$MCIL_PARAMS_PORT
MCIL_METRICS_ENDPOINT=tcp://$dash_addr:$MCIL_METRICS_PORT
MCIL_RESULTS_ENDPOINT=tcp://$dash_addr:$MCIL_RESULTS_PORT
ENDPOINTS
mv -f "$tmp" "$MCIL_ENDPOINTS"
# shellcheck disable=SC1090
source "$MCIL_ENDPOINTS"
export MCIL_LEARNER_RANKS MCIL_RANK_HOSTS MCIL_RANK_ADDRS MCIL_PARAMS_ENDPOINT MCIL_METRICS_ENDPOINT MCIL_RESULTS_ENDPOINT
mcil_log "learner job $SLURM_JOB_ID: $ranks ranks, batch endpoints ${batch_endpoints[*]}, params $MCIL_PARAMS_ENDPOINT"

threads="${MCIL_THREADS:-$(( ${SLURM_CPUS_ON_NODE:-$rpn} / rpn ))}"
[ "$threads" -ge 1 ] || threads=1
export MCIL_THREADS="$threads"
# the ranks' step first, then the dashboard beside it on node 0 (--overlap: it shares that
# node's CPUs and memory with rank 0 instead of waiting for them).
srun --mpi=pmix --distribution=block --ntasks="$ranks" --ntasks-per-node="$rpn" \
  --cpus-per-task="$threads" --overlap --kill-on-bad-exit=1 "$MCIL_CLUSTER_DIR/learner-rank.sh" &
learner=$!
if [ "${MCIL_DASHBOARD:-0}" = 1 ]; then
  mcil_curve_sets
  srun --overlap --nodes=1 --cpus-per-task=1 --ntasks=1 --nodelist="${hosts[0]}" \
    "$MCIL_BIN" dashboard --config "$MCIL_CONFIG" "${MCIL_SETS[@]}" \
    --set "net.metrics_endpoint=$MCIL_METRICS_ENDPOINT" --set "net.results_endpoint=$MCIL_RESULTS_ENDPOINT" \
    > "$MCIL_RUN/dashboard.$SLURM_JOB_ID.log" 2>&1 &
  dashboard=$!
fi

rc=0
wait "$learner" || rc=$?
mcil_log "learner ranks exited with status $rc"
if [ -n "${dashboard:-}" ]; then kill -TERM "$dashboard" 2>/dev/null || true; wait "$dashboard" || true; fi
exit "$rc"
