#!/usr/bin/env bash
# submits a whole cluster run of the paper config as dependent Slurm jobs:
#   collect (play) -> annotate -> learner (CURVE keys, then R MPI ranks) -> loaders + evaluators
# loaders and evaluators start once the learner job runs (they wait for its endpoints file) and
# end with it. settings: see common.sh (MCIL_SHARED is required) and below; any extra arguments
# are passed to every sbatch call (e.g. --account=X --partition=Y).
#   MCIL_LEARNER_NODES (8)  MCIL_LOADERS (16)  MCIL_LOADER_NODES (2)  MCIL_EVAL_NODES (1)
#   MCIL_SKIP_DATA=1        skip collect and annotate (data already on shared storage)
#   MCIL_NO_EVAL=1          no evaluators job
#   MCIL_DASHBOARD=1        dashboard on the learner's first node (log in $MCIL_RUN)
# prints one line per job: "<name> <job id>".
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
export MCIL_CLUSTER_DIR="$here"
# shellcheck source=common.sh
source "$here/common.sh"
mkdir -p "$MCIL_RUN"

count() { [[ "$2" =~ ^[1-9][0-9]*$ ]] || mcil_die "$1=$2 is not a positive integer"; echo "$2"; }
learner_nodes="$(count MCIL_LEARNER_NODES "${MCIL_LEARNER_NODES:-8}")"
loaders="$(count MCIL_LOADERS "${MCIL_LOADERS:-16}")"
export MCIL_LOADERS="$loaders"   # the learner ranks are told how many loaders feed them
loader_nodes="$(count MCIL_LOADER_NODES "${MCIL_LOADER_NODES:-2}")"
eval_nodes="$(count MCIL_EVAL_NODES "${MCIL_EVAL_NODES:-1}")"
ranks=$((learner_nodes * MCIL_RANKS_PER_NODE))
mcil_check_ports "$ranks"
[ "$loaders" -ge "$ranks" ] || mcil_die "MCIL_LOADERS=$loaders < $ranks learner ranks: every rank needs a loader (loader k feeds rank k mod R)"

# sbatch --parsable prints "id" or "id;cluster".
submit() {
  local out
  out="$(sbatch --parsable --chdir="$MCIL_RUN" --export=ALL "$@")" || mcil_die "sbatch $* failed"
  echo "${out%%;*}"
}

dep=()
if [ "${MCIL_SKIP_DATA:-0}" != 1 ]; then
  jc="$(submit "$@" "$here/collect.sbatch")"
  echo "collect $jc"
  ja="$(submit "$@" --dependency="afterok:$jc" "$here/annotate.sbatch")"
  echo "annotate $ja"
  dep=(--dependency="afterok:$ja")
fi
jl="$(submit "$@" "${dep[@]}" --nodes="$learner_nodes" --ntasks-per-node="$MCIL_RANKS_PER_NODE" "$here/learner.sbatch")"
echo "learner $jl"
export MCIL_LEARNER_JOBID="$jl"
jd="$(submit "$@" --dependency="after:$jl" --nodes="$loader_nodes" --ntasks="$loaders" "$here/loaders.sbatch")"
echo "loaders $jd"
if [ "${MCIL_NO_EVAL:-0}" != 1 ]; then
  je="$(submit "$@" --dependency="after:$jl" --nodes="$eval_nodes" "$here/evaluators.sbatch")"
  echo "evaluators $je"
fi
