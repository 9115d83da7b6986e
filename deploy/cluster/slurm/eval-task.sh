#!/usr/bin/env bash
# one live-evaluator task (run by srun in evaluators.sbatch): M evaluator processes on this node.
# every task appends to the one shared results file: live evaluators split each round by claiming
# episodes next to it (evaluator/live.h), so tasks on several nodes share the work.
set -euo pipefail
# shellcheck source=common.sh
source "$MCIL_CLUSTER_DIR/common.sh"
# shellcheck disable=SC1090
source "$MCIL_ENDPOINTS"
t="${SLURM_PROCID:?not a Slurm task (SLURM_PROCID unset)}"
mcil_curve_sets
read -ra extra <<<"${MCIL_EVAL_ARGS:-}"
evals=()
if [ -n "${MCIL_EVALUATORS:-}" ]; then evals=(--evaluators "$MCIL_EVALUATORS"); fi
mcil_run_restarting "evaluator task $t" "$MCIL_BIN" eval --live "${evals[@]}" --config "$MCIL_CONFIG" "${MCIL_SETS[@]}" \
  --id "$(( ${MCIL_EVAL_ID_BASE:-0} + t ))" --results "$MCIL_RUN/results.jsonl" --append \
  --set "net.params_endpoint=${MCIL_PARAMS_ENDPOINT:?}" \
  --set "net.results_endpoint=${MCIL_RESULTS_ENDPOINT:?}" \
  "${extra[@]}"
