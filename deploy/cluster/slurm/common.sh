# shellcheck shell=bash
# sourced by every script in deploy/cluster/slurm/: paths on shared storage, ports, host
# addresses and the --set overrides every mcil process of a cluster run gets.
#
# settings (environment; submit.sh passes them on to every job):
#   MCIL_SHARED        shared filesystem root seen by every node (required)
#   MCIL_BIN           the mcil binary on every node (default: mcil on PATH)
#   MCIL_CONFIG        embedded config name or .pbtxt path (default: paper)
#   MCIL_PLAY          play shards          (default: $MCIL_SHARED/data/play)
#   MCIL_ANNOTATIONS   annotation file      (default: $MCIL_SHARED/data/lang/annotations.bin)
#   MCIL_RUN           checkpoints, logs, endpoints, results (default: $MCIL_SHARED/runs/paper)
#   MCIL_CURVE         1: CURVE authentication and encryption on every socket, a key pair per
#                      role with an allow-list per socket (net/README.md "CURVE") (default: 1)
#   MCIL_KEYS          CURVE key directory, mode 0700; learner.sbatch makes the keys there before
#                      its ranks start, once (delete it for new keys) (default: $MCIL_RUN/keys)
#   MCIL_BATCH_PORT    learner rank r binds this + r (default: 5570)
#   MCIL_PARAMS_PORT / MCIL_METRICS_PORT / MCIL_RESULTS_PORT   (defaults: 5571 / 5572 / 5573)
#   MCIL_RANKS_PER_NODE  learner ranks per node (default: 1; the learner is CPU C++ today)
#   MCIL_ADDR_SUFFIX   appended to node names before resolving (e.g. -ib for an IPoIB name)
#   MCIL_POLL_S        how often loaders/evaluators check the learner job (default: 30)

mcil_die() { echo "mcil-slurm: error: $*" >&2; exit 1; }
mcil_log() { echo "mcil-slurm: $*" >&2; }

: "${MCIL_SHARED:?set MCIL_SHARED to a directory on storage shared by every node}"
[ -d "$MCIL_SHARED" ] || mcil_die "MCIL_SHARED=$MCIL_SHARED is not a directory (create it on the shared filesystem)"
MCIL_BIN="${MCIL_BIN:-mcil}"
MCIL_CONFIG="${MCIL_CONFIG:-paper}"
MCIL_PLAY="${MCIL_PLAY:-$MCIL_SHARED/data/play}"
MCIL_ANNOTATIONS="${MCIL_ANNOTATIONS:-$MCIL_SHARED/data/lang/annotations.bin}"
MCIL_RUN="${MCIL_RUN:-$MCIL_SHARED/runs/paper}"
MCIL_CURVE="${MCIL_CURVE:-1}"
MCIL_KEYS="${MCIL_KEYS:-$MCIL_RUN/keys}"
MCIL_BATCH_PORT="${MCIL_BATCH_PORT:-5570}"
MCIL_PARAMS_PORT="${MCIL_PARAMS_PORT:-5571}"
MCIL_METRICS_PORT="${MCIL_METRICS_PORT:-5572}"
MCIL_RESULTS_PORT="${MCIL_RESULTS_PORT:-5573}"
MCIL_RANKS_PER_NODE="${MCIL_RANKS_PER_NODE:-1}"
MCIL_ADDR_SUFFIX="${MCIL_ADDR_SUFFIX:-}"
MCIL_POLL_S="${MCIL_POLL_S:-30}"
MCIL_ENDPOINTS="$MCIL_RUN/endpoints.env"
export MCIL_SHARED MCIL_BIN MCIL_CONFIG MCIL_PLAY MCIL_ANNOTATIONS MCIL_RUN MCIL_CURVE MCIL_KEYS \
  MCIL_BATCH_PORT MCIL_PARAMS_PORT MCIL_METRICS_PORT MCIL_RESULTS_PORT MCIL_RANKS_PER_NODE \
  MCIL_ADDR_SUFFIX MCIL_POLL_S MCIL_ENDPOINTS

for v in MCIL_BATCH_PORT MCIL_PARAMS_PORT MCIL_METRICS_PORT MCIL_RESULTS_PORT MCIL_RANKS_PER_NODE; do
  if ! [[ "${!v}" =~ ^[0-9]+$ ]] || [ "${!v}" -lt 1 ]; then mcil_die "$v=${!v} is not a positive integer"; fi
done
case "$MCIL_CURVE" in 0|1) ;; *) mcil_die "MCIL_CURVE=$MCIL_CURVE: use 1 (on) or 0 (off)" ;; esac

# the node names of this job, one a line, in Slurm's order (rank order under block distribution).
mcil_job_hosts() {
  : "${SLURM_JOB_NODELIST:?not inside a Slurm allocation (SLURM_JOB_NODELIST unset)}"
  scontrol show hostnames "$SLURM_JOB_NODELIST"
}

# a node name -> the IPv4 address to bind/connect (ZeroMQ binds need a numeric address);
# a name that does not resolve is kept as it is (connecting sockets resolve it themselves).
mcil_addr() {
  local name="$1$MCIL_ADDR_SUFFIX" ip
  ip="$(getent ahostsv4 "$name" 2>/dev/null | awk 'NR == 1 { print $1; exit }')" || true
  echo "${ip:-$name}"
}

# learner ranks share a node when MCIL_RANKS_PER_NODE > 1: rank r binds BATCH_PORT + r there, so
# the other ports must lie outside BATCH_PORT .. BATCH_PORT + R - 1 (they do by default for 1).
mcil_check_ports() {
  local ranks="$1" p
  [ "$ranks" -ge 1 ] || mcil_die "learner ranks must be >= 1 (got $ranks)"
  [ $((MCIL_BATCH_PORT + ranks - 1)) -le 65535 ] || mcil_die "MCIL_BATCH_PORT=$MCIL_BATCH_PORT + $ranks ranks leaves the port range"
  [ "$MCIL_RANKS_PER_NODE" -gt 1 ] || return 0
  for p in "$MCIL_PARAMS_PORT" "$MCIL_METRICS_PORT" "$MCIL_RESULTS_PORT"; do
    if [ "$p" -ge "$MCIL_BATCH_PORT" ] && [ "$p" -lt $((MCIL_BATCH_PORT + MCIL_RANKS_PER_NODE)) ]; then
      mcil_die "port $p is also a learner rank's batch port ($MCIL_BATCH_PORT..$((MCIL_BATCH_PORT + MCIL_RANKS_PER_NODE - 1)) on one node); set MCIL_PARAMS_PORT/MCIL_METRICS_PORT/MCIL_RESULTS_PORT above $((MCIL_BATCH_PORT + ranks - 1))"
    fi
  done
}

# the key roles of `mcil net-keygen`: one pair each (net/curve.h).
MCIL_KEY_ROLES=(learner dashboard loader evaluator)

# the run's CURVE keys, made once (learner.sbatch, before its ranks start) in a directory only
# the run's user can enter; a requeued learner keeps them.
mcil_make_keys() {
  [ "$MCIL_CURVE" = 1 ] || return 0
  local role missing=0
  for role in "${MCIL_KEY_ROLES[@]}"; do
    if [ ! -s "$MCIL_KEYS/$role.pub" ] || [ ! -s "$MCIL_KEYS/$role.secret" ]; then missing=1; fi
  done
  [ "$missing" = 1 ] || return 0
  (umask 077 && mkdir -p "$MCIL_KEYS") || mcil_die "cannot create the CURVE key directory $MCIL_KEYS"
  chmod 700 "$MCIL_KEYS" || mcil_die "cannot make $MCIL_KEYS private (chmod 700)"
  mcil_log "making CURVE keys (a pair per role) in $MCIL_KEYS"
  "$MCIL_BIN" net-keygen --dir "$MCIL_KEYS"
}

# CURVE keys must exist before anything binds or connects: every role's public key and the
# secret of each role given (learner, dashboard, loader, evaluator).
mcil_check_keys() {
  [ "$MCIL_CURVE" = 1 ] || return 0
  local f need=()
  for f in "${MCIL_KEY_ROLES[@]}"; do need+=("$f.pub"); done
  for f in "$@"; do need+=("$f.secret"); done
  for f in "${need[@]}"; do
    [ -s "$MCIL_KEYS/$f" ] || mcil_die "CURVE is on but $MCIL_KEYS/$f is missing: run '$MCIL_BIN net-keygen --dir $MCIL_KEYS' (learner.sbatch does) or set MCIL_CURVE=0"
  done
}

# the --set overrides shared by every process: CURVE keys.
mcil_curve_sets() {
  MCIL_SETS=()
  if [ "$MCIL_CURVE" = 1 ]; then MCIL_SETS+=(--set "net.curve_key_dir=$MCIL_KEYS"); fi
}

# wait for the learner job's endpoints file (written by learner.sbatch) and load it. with
# MCIL_LEARNER_JOBID set, a file left by another learner job is not taken.
mcil_load_endpoints() {
  local waited=0 limit="${MCIL_WAIT_ENDPOINTS_S:-86400}"
  while :; do
    if [ -f "$MCIL_ENDPOINTS" ]; then
      # shellcheck disable=SC1090
      source "$MCIL_ENDPOINTS"
      if [ -z "${MCIL_LEARNER_JOBID:-}" ] || [ "$MCIL_LEARNER_JOBID" = "${MCIL_ENDPOINTS_JOBID:-}" ]; then
        return 0
      fi
    fi
    [ "$waited" -lt "$limit" ] || mcil_die "no endpoints from learner job ${MCIL_LEARNER_JOBID:-?} in $MCIL_ENDPOINTS after ${limit}s"
    sleep "$MCIL_POLL_S"; waited=$((waited + MCIL_POLL_S))
  done
}

# true while the learner job is queued, running or requeued (no MCIL_LEARNER_JOBID: always).
mcil_learner_alive() {
  [ -n "${MCIL_LEARNER_JOBID:-}" ] || return 0
  local state
  state="$(squeue -h -j "$MCIL_LEARNER_JOBID" -o %T 2>/dev/null | head -n 1)" || true
  case "$state" in
    PENDING|RUNNING|CONFIGURING|REQUEUED|REQUEUE_HOLD|REQUEUE_FED|RESIZING|SUSPENDED|COMPLETING) return 0 ;;
    *) return 1 ;;
  esac
}

# run a job step ("$@", an srun line) for as long as the learner job lives; restart it when the
# learner was requeued onto other nodes (new endpoints), stop it when the learner job is over.
mcil_follow_learner() {
  local stamp pid rc i
  while :; do
    mcil_load_endpoints
    stamp="$MCIL_ENDPOINTS_STAMP"
    "$@" &
    pid=$!
    while :; do
      if ! kill -0 "$pid" 2>/dev/null; then
        rc=0; wait "$pid" || rc=$?
        return "$rc"
      fi
      if ! mcil_learner_alive; then
        mcil_log "learner job $MCIL_LEARNER_JOBID has ended: stopping this step"
        kill -TERM "$pid" 2>/dev/null || true; wait "$pid" || true
        return 0
      fi
      if [ -f "$MCIL_ENDPOINTS" ] && [ "$(sed -n 's/^MCIL_ENDPOINTS_STAMP=//p' "$MCIL_ENDPOINTS")" != "$stamp" ]; then
        mcil_log "learner endpoints changed (requeued): restarting this step"
        kill -TERM "$pid" 2>/dev/null || true; wait "$pid" || true
        break
      fi
      for ((i = 0; i < MCIL_POLL_S * 4; i++)); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
    done
  done
}

# run "$@" (as NAME in messages) until it exits 0; restart it after a failure, at most
# MCIL_MAX_RESTARTS times, MCIL_RESTART_DELAY_S apart. SIGTERM/SIGINT are passed on to it.
mcil_run_restarting() {
  local name="$1" rc restarts=0
  shift
  MCIL_CHILD=""
  trap 'if [ -n "$MCIL_CHILD" ]; then kill -TERM "$MCIL_CHILD" 2>/dev/null; wait "$MCIL_CHILD"; fi; exit 143' TERM INT
  while :; do
    "$@" &
    MCIL_CHILD=$!
    rc=0; wait "$MCIL_CHILD" || rc=$?
    MCIL_CHILD=""
    [ "$rc" -ne 0 ] || return 0
    restarts=$((restarts + 1))
    [ "$restarts" -le "${MCIL_MAX_RESTARTS:-20}" ] || mcil_die "$name failed $restarts times (last status $rc); giving up"
    mcil_log "$name exited with status $rc; restart $restarts in ${MCIL_RESTART_DELAY_S:-10}s"
    sleep "${MCIL_RESTART_DELAY_S:-10}"
  done
}
