#!/usr/bin/env bash
# checks deploy/cluster offline, in seconds: bash -n and shellcheck (when installed) of the Slurm
# scripts, a YAML parse and consistency checks of every Kubernetes manifest, and a dry run of the
# Slurm scripts with fake SLURM_* variables and stub scontrol/srun/sbatch/squeue/getent/mcil on
# PATH that record the commands; the recorded mcil lines are checked against the address logic
# and, with MCIL_CHECK_BIN=<built mcil>, every flag against `mcil <command> --help`.
#   deploy/cluster/check.sh            (ctest: deploy_cluster_check)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
slurm="$here/slurm"
fails=0
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
export MCIL_K8S_LINES="$tmp/k8s-lines.tsv" MCIL_TMP="$tmp" MCIL_STUBS="$tmp/bin"
ok() { echo "ok    $*"; }
bad() { echo "FAIL  $*"; fails=$((fails + 1)); }
expect_line() {  # expect_line FILE DESCRIPTION FIXED-STRING...: one line holding every string
  local file="$1" what="$2" lines
  shift 2
  lines="$(cat "$file")"
  for s in "$@"; do lines="$(grep -F -- "$s" <<<"$lines")" || break; done
  if [ -n "$lines" ]; then ok "$what"; else bad "$what: no line in $(basename "$file") with: $*"; fi
}

# ---- 1. shell syntax and lint
for f in "$slurm"/*.sh "$slurm"/*.sbatch "$here/check.sh"; do
  if bash -n "$f"; then ok "bash -n $(basename "$f")"; else bad "bash -n $(basename "$f")"; fi
done
if command -v shellcheck >/dev/null; then
  if (cd "$slurm" && shellcheck -x ./*.sh ./*.sbatch) && shellcheck "$here/check.sh"; then ok "shellcheck"; else bad "shellcheck"; fi
else
  echo "skip  shellcheck not installed (apt-get install shellcheck)"
fi

# ---- stubs for the dry runs: they record the commands instead of running them
bin="$tmp/bin"; mkdir -p "$bin"
export FAKE_LOG="$tmp/calls.log"
all_calls="$tmp/all-calls.log"; : > "$all_calls"
cat > "$bin/scontrol" <<'EOF'
#!/usr/bin/env bash
[ "$1 $2" = "show hostnames" ] && [ "$3" = "$SLURM_JOB_NODELIST" ] || { echo "stub scontrol: unexpected: $*" >&2; exit 1; }
printf '%s\n' $FAKE_HOSTS
EOF
cat > "$bin/getent" <<'EOF'
#!/usr/bin/env bash
# node01 -> 10.0.0.1; anything else does not resolve
[ "$1" = ahostsv4 ] && [[ "$2" =~ ^node0*([0-9]+)$ ]] || exit 2
echo "10.0.0.${BASH_REMATCH[1]}   STREAM $2"
EOF
cat > "$bin/srun" <<'EOF'
#!/usr/bin/env bash
# records the srun line, then runs its tasks here with SLURM_PROCID/SLURMD_NODENAME set (block).
echo "srun $*" >> "$FAKE_LOG"
n="${SLURM_NTASKS:-1}" per="${SLURM_NTASKS_PER_NODE:-1}" node=""
while [ $# -gt 0 ]; do
  case "$1" in
    --ntasks=*) n="${1#*=}" ;; -n) n="$2"; shift ;; --ntasks-per-node=*) per="${1#*=}" ;;
    --nodelist=*) node="${1#*=}" ;; --*) ;; *) break ;;
  esac
  shift
done
read -ra hosts <<<"$FAKE_HOSTS"
pids=()
trap 'kill -TERM "${pids[@]}" 2>/dev/null; wait; exit 143' TERM INT
for ((i = 0; i < n; i++)); do
  SLURM_PROCID=$i SLURMD_NODENAME="${node:-${hosts[i / per]}}" "$@" &
  pids+=($!)
done
rc=0
for p in "${pids[@]}"; do wait "$p" || rc=$?; done
exit "$rc"
EOF
cat > "$bin/sbatch" <<'EOF'
#!/usr/bin/env bash
echo "sbatch $*" >> "$FAKE_LOG"
n=$(( $(grep -c '^sbatch ' "$FAKE_LOG") + 1000 ))
echo "$n;cluster0"
EOF
cat > "$bin/squeue" <<'EOF'
#!/usr/bin/env bash
if [ -f "$FAKE_LEARNER_ALIVE" ]; then echo RUNNING; fi
EOF
cat > "$bin/mcil" <<'EOF'
#!/usr/bin/env bash
# records its arguments, tab-separated, with the task it ran as
(IFS=$'\t'; echo "mcil[${SLURMD_NODENAME:-}:${SLURM_PROCID:-}]"$'\t'"$*") >> "$FAKE_LOG"
if [ "$1" = collect ]; then while [ $# -gt 0 ]; do [ "$1" != --out ] || mkdir -p "$2"; shift; done; fi
if [ -n "${FAKE_MCIL_SLEEP:-}" ]; then sleep "$FAKE_MCIL_SLEEP" & wait $!; fi
exit "${FAKE_MCIL_RC:-0}"
EOF
chmod +x "$bin"/*

# ---- 2. manifests
if python3 - "$here/k8s" "$root/configs/paper.pbtxt" <<'PY'
import glob, os, shlex, sys
k8s, paper = sys.argv[1], sys.argv[2]
try:
    import yaml
except ImportError:
    print("FAIL  python3 yaml missing (apt-get install python3-yaml)"); sys.exit(1)
bad = 0
def fail(m):
    global bad; bad += 1; print("FAIL  " + m)
docs = {}
for f in sorted(glob.glob(os.path.join(k8s, "*.yaml"))):
    try:
        ds = [d for d in yaml.safe_load_all(open(f)) if d is not None]
    except yaml.YAMLError as e:
        fail(f"{os.path.basename(f)}: {e}"); continue
    for d in ds:
        if not isinstance(d, dict) or not {"apiVersion", "kind"} <= d.keys():
            fail(f"{os.path.basename(f)}: a document without apiVersion/kind"); continue
        if d["kind"] != "Kustomization" and not (d.get("metadata") or {}).get("name"):
            fail(f"{os.path.basename(f)}: {d['kind']} without metadata.name"); continue
        docs.setdefault(d["kind"], []).append((os.path.basename(f), d))
    print(f"ok    yaml {os.path.basename(f)}: {len(ds)} document(s)")
def one(kind, name):
    for f, d in docs.get(kind, []):
        if d["metadata"]["name"] == name: return d
    fail(f"no {kind} {name}"); return None
def pods(d):
    if d["kind"] == "MPIJob":
        return [(r, s["template"]["spec"]) for r, s in d["spec"]["mpiReplicaSpecs"].items()]
    if d["kind"] in ("Deployment", "StatefulSet", "Job"):
        return [(d["kind"], d["spec"]["template"]["spec"])]
    return []
# every mcil command line, for the flag check: (where, [args after "mcil"])
lines = []
claims = {f"{d['metadata']['name']}" for _, d in docs.get("PersistentVolumeClaim", [])}
configmaps = {d["metadata"]["name"]: d for _, d in docs.get("ConfigMap", [])}
secrets = {d["metadata"]["name"] for _, d in docs.get("Secret", [])}
for kind in list(docs):
    for f, d in docs[kind]:
        for role, spec in pods(d):
            vols = {v["name"]: v for v in spec.get("volumes", [])}
            for c in spec.get("initContainers", []) + spec["containers"]:
                where = f"{f} {role}/{c['name']}"
                if not c.get("image"): fail(f"{where}: no image")
                for m in c.get("volumeMounts", []):
                    v = vols.get(m["name"])
                    if v is None: fail(f"{where}: mount {m['name']} has no volume"); continue
                    if "persistentVolumeClaim" in v and v["persistentVolumeClaim"]["claimName"] not in claims:
                        fail(f"{where}: unknown claim {v['persistentVolumeClaim']['claimName']}")
                    if "configMap" in v and v["configMap"]["name"] not in configmaps:
                        fail(f"{where}: unknown ConfigMap {v['configMap']['name']}")
                    if "secret" in v and v["secret"]["secretName"] not in secrets:
                        fail(f"{where}: unknown Secret {v['secret']['secretName']}")
                argv = list(c.get("command", [])) + list(c.get("args", []))
                env = {e["name"]: e["value"] for e in c.get("env", []) if "value" in e}
                if argv[:2] == ["/bin/sh", "-c"] and d["kind"] == "StatefulSet":
                    # a dry run of the pod's script for every ordinal, with the stub mcil
                    import subprocess
                    R = int(env.get("MCIL_LEARNER_RANKS", "0"))
                    for k in range(d["spec"]["replicas"]):
                        log = os.path.join(os.environ["MCIL_TMP"], "k8s-pod.log")
                        open(log, "w").close()
                        run_env = dict(os.environ, **env, HOSTNAME=f"{d['metadata']['name']}-{k}", FAKE_LOG=log,
                                       PATH=os.environ["MCIL_STUBS"] + ":" + os.environ["PATH"])
                        p = subprocess.run(["/bin/sh", "-c", argv[2]], env=run_env, capture_output=True, text=True)
                        got = [l.rstrip("\n").split("\t")[1:] for l in open(log) if l.startswith("mcil[")]
                        if p.returncode != 0 or len(got) != 1:
                            fail(f"{where}: pod {k}: script failed ({p.returncode}): {p.stderr.strip()}"); continue
                        lines.append((where, got[0]))
                        want = f"net.batch_endpoint=tcp://mcil-learner-{k % R}:{5570 + k % R}" if R else None
                        if want not in got[0] or got[0][got[0].index("--loader-id") + 1] != str(k):
                            fail(f"{where}: pod {k}: expected --loader-id {k} and {want}, got {got[0]}")
                    print(f"ok    {where}: pod k runs loader k for rank k mod {R} (dry run of {d['spec']['replicas']} pods)")
                    continue
                if argv[:2] == ["/bin/sh", "-c"]:
                    argv = shlex.split(argv[2].replace("\\\n", " "), comments=True)
                for i, a in enumerate(argv):
                    if a == "mcil" and i + 1 < len(argv):
                        end = next((j for j in range(i + 1, len(argv)) if argv[j] in (";", "&&", "||")), len(argv))
                        lines.append((where, argv[i + 1:end]))
# the ConfigMap holds configs/paper.pbtxt as it is
cm = configmaps.get("mcil-config")
if cm is not None:
    if cm["data"].get("paper.pbtxt") == open(paper).read(): print("ok    ConfigMap mcil-config == configs/paper.pbtxt")
    else: fail("ConfigMap mcil-config's paper.pbtxt differs from configs/paper.pbtxt (copy it again)")
# R agrees between the MPIJob, mpirun -np, net.learner_ranks, the rank Services and the loaders
job = one("MPIJob", "mcil-learner")
if job is not None:
    R = job["spec"]["mpiReplicaSpecs"]["Worker"]["replicas"]
    la = job["spec"]["mpiReplicaSpecs"]["Launcher"]["template"]["spec"]["containers"][0]["args"]
    if la[la.index("-np") + 1] != str(R): fail(f"mpirun -np {la[la.index('-np') + 1]} != Worker replicas {R}")
    if f"net.learner_ranks={R}" not in la: fail(f"launcher args lack net.learner_ranks={R}")
    svcs = {d["metadata"]["name"]: d for _, d in docs.get("Service", [])}
    for r in range(R):
        s = svcs.get(f"mcil-learner-{r}")
        if s is None: fail(f"no Service mcil-learner-{r}"); continue
        if s["spec"]["selector"].get("training.kubeflow.org/replica-index") != str(r): fail(f"Service mcil-learner-{r}: selector is not replica-index {r}")
        if 5570 + r not in [p["port"] for p in s["spec"]["ports"]]: fail(f"Service mcil-learner-{r} lacks port {5570 + r}")
    if any(n.startswith("mcil-learner-") and int(n.rsplit("-", 1)[1]) >= R for n in svcs if n.rsplit("-", 1)[1].isdigit()):
        fail(f"a Service for a learner rank >= {R}")
    wl = job["spec"]["mpiReplicaSpecs"]["Worker"]["template"]["metadata"]["labels"]
    if wl.get("app.kubernetes.io/component") != "learner-worker": fail("worker pods lack the label the rank Services select")
    ld = one("StatefulSet", "mcil-loader")
    if ld is not None:
        env = {e["name"]: e.get("value") for e in ld["spec"]["template"]["spec"]["containers"][0].get("env", [])}
        if env.get("MCIL_LEARNER_RANKS") != str(R): fail(f"loaders' MCIL_LEARNER_RANKS {env.get('MCIL_LEARNER_RANKS')} != {R}")
        if ld["spec"]["replicas"] < R: fail(f"{ld['spec']['replicas']} loaders < {R} ranks: a rank would get no batches")
        if la[la.index("--loaders") + 1] != str(ld["spec"]["replicas"]): fail(f"learn --loaders {la[la.index('--loaders') + 1]} != {ld['spec']['replicas']} loader replicas")
    print(f"ok    R = {R} learner ranks consistent across MPIJob, Services and loaders")
with open(os.environ["MCIL_K8S_LINES"], "w") as out:
    for where, a in lines: out.write(where + "\t" + "\t".join(a) + "\n")
print(f"ok    {len(lines)} mcil command lines in the manifests")
sys.exit(1 if bad else 0)
PY
then :; else bad "kubernetes manifests (above)"; fi

# ---- 3. dry run of the Slurm scripts with the stubs
shared="$tmp/shared"; keys="$shared/runs/paper/keys"; mkdir -p "$keys" "$shared/data/play" "$shared/data/lang"
for f in learner dashboard loader evaluator; do echo "fake-key" > "$keys/$f.pub"; echo "fake-key" > "$keys/$f.secret"; done
touch "$shared/data/play/.mcil-collect-done"; echo x > "$shared/data/lang/annotations.bin"
run_env=(env PATH="$bin:$PATH" MCIL_SHARED="$shared" MCIL_CLUSTER_DIR="$slurm" MCIL_BIN="$bin/mcil" MCIL_POLL_S=1
         FAKE_LEARNER_ALIVE="$tmp/learner-alive" SLURM_CPUS_ON_NODE=32)
log() { cat "$FAKE_LOG"; }

# submit.sh: the job chain and its dependencies
cat "$FAKE_LOG" >> "$all_calls" 2>/dev/null || true; : > "$FAKE_LOG"
if out="$("${run_env[@]}" MCIL_LEARNER_NODES=4 MCIL_LOADERS=6 bash "$slurm/submit.sh" --account=acct 2>&1)"; then
  ok "submit.sh ran"
else bad "submit.sh failed: $out"; fi
expect_line "$FAKE_LOG" "submit: collect first" "sbatch --parsable" "--account=acct" "collect.sbatch"
expect_line "$FAKE_LOG" "submit: annotate after collect" "--dependency=afterok:1001" "annotate.sbatch"
expect_line "$FAKE_LOG" "submit: learner after annotate, 4 nodes" "--dependency=afterok:1002" "--nodes=4" "learner.sbatch"
expect_line "$FAKE_LOG" "submit: loaders once the learner runs" "--dependency=after:1003" "--ntasks=6" "loaders.sbatch"
expect_line "$FAKE_LOG" "submit: evaluators once the learner runs" "--dependency=after:1003" "evaluators.sbatch"
if [[ "$out" == *"learner 1003"* ]]; then ok "submit prints job ids"; else bad "submit output: $out"; fi

# learner.sbatch: 4 nodes, one rank each; rank r binds its own node's address at 5570 + r
cat "$FAKE_LOG" >> "$all_calls" 2>/dev/null || true; : > "$FAKE_LOG"
lenv=("${run_env[@]}" MCIL_LOADERS=6 SLURM_JOB_ID=1003 SLURM_JOB_NODELIST="node[01-04]" SLURM_NTASKS=4 FAKE_HOSTS="node01 node02 node03 node04")
if out="$("${lenv[@]}" MCIL_DASHBOARD=1 bash "$slurm/learner.sbatch" 2>&1)"; then ok "learner.sbatch ran"; else bad "learner.sbatch failed: $out"; fi
expect_line "$FAKE_LOG" "learner: srun --mpi=pmix, 4 ranks, block" "srun --mpi=pmix --distribution=block --ntasks=4"
for r in 0 1 2 3; do
  expect_line "$FAKE_LOG" "learner rank $r on node0$((r + 1)) binds 10.0.0.$((r + 1)) (port 5570 + $r)" \
    "mcil[node0$((r + 1)):$r]"$'\t'"learn" $'\t'"net.batch_endpoint=tcp://10.0.0.$((r + 1)):5570"$'\t' \
    $'\t'"net.learner_ranks=4"$'\t' $'\t'"net.params_endpoint=tcp://10.0.0.1:5571"$'\t' \
    $'\t'"net.metrics_endpoint=tcp://10.0.0.1:5572" $'\t'"net.curve_key_dir=$keys"$'\t' \
    $'\t'"--resume"$'\t' $'\t'"--threads"$'\t'"32"$'\t' $'\t'"--loaders"$'\t'"6"$'\t' $'\t'"--checkpoint-dir"$'\t'"$shared/runs/paper/ckpt"$'\t'
done
expect_line "$FAKE_LOG" "dashboard on node01 binds the metrics and results ports" \
  $'\t'"dashboard"$'\t' "net.metrics_endpoint=tcp://10.0.0.1:5572" "net.results_endpoint=tcp://10.0.0.1:5573"
ep="$shared/runs/paper/endpoints.env"
expect_line "$ep" "endpoints.env lists rank r at 5570 + r" \
  'MCIL_BATCH_ENDPOINTS="tcp://10.0.0.1:5570 tcp://10.0.0.2:5571 tcp://10.0.0.3:5572 tcp://10.0.0.4:5573"'
expect_line "$ep" "endpoints.env names its job" "MCIL_ENDPOINTS_JOBID=1003"
cp "$ep" "$tmp/endpoints.4"

# two ranks per node: ports must move out of the batch range, else a clear error
cat "$FAKE_LOG" >> "$all_calls" 2>/dev/null || true; : > "$FAKE_LOG"
l2=("${run_env[@]}" SLURM_JOB_ID=1100 SLURM_JOB_NODELIST="node[01-02]" SLURM_NTASKS=4 FAKE_HOSTS="node01 node02" MCIL_RANKS_PER_NODE=2)
if out="$("${l2[@]}" bash "$slurm/learner.sbatch" 2>&1)"; then bad "2 ranks per node with port 5571 for params was accepted"
elif [[ "$out" == *"is also a learner rank's batch port"* ]]; then ok "port clash refused: ${out##*error: }"
else bad "port clash: unexpected message: $out"; fi
if out="$("${l2[@]}" MCIL_PARAMS_PORT=5581 MCIL_METRICS_PORT=5582 MCIL_RESULTS_PORT=5583 bash "$slurm/learner.sbatch" 2>&1)"; then
  ok "learner.sbatch with 2 ranks per node ran"; else bad "2 ranks per node failed: $out"; fi
expect_line "$FAKE_LOG" "rank 1 shares node01 (binds 10.0.0.1:5571)" "mcil[node01:1]" "net.batch_endpoint=tcp://10.0.0.1:5570"$'\t'
expect_line "$FAKE_LOG" "rank 2 on node02 (binds 10.0.0.2:5572)" "mcil[node02:2]" "net.batch_endpoint=tcp://10.0.0.2:5570"$'\t' "net.params_endpoint=tcp://10.0.0.1:5581"

# errors say what is wrong
if out="$(env -u MCIL_SHARED PATH="$bin:$PATH" MCIL_CLUSTER_DIR="$slurm" bash "$slurm/learner.sbatch" 2>&1)"; then bad "no MCIL_SHARED accepted"
elif [[ "$out" == *"set MCIL_SHARED"* ]]; then ok "no MCIL_SHARED: clear error"; else bad "no MCIL_SHARED: $out"; fi
# no keys yet: learner.sbatch makes them (the stub mcil's net-keygen writes no files, so the check after it stops the
# job, naming the keygen command) in a private directory, before any rank starts
cat "$FAKE_LOG" >> "$all_calls" 2>/dev/null || true; : > "$FAKE_LOG"
if out="$("${lenv[@]}" MCIL_KEYS="$tmp/nokeys" bash "$slurm/learner.sbatch" 2>&1)"; then bad "missing CURVE keys accepted"
elif [[ "$out" == *"net-keygen --dir $tmp/nokeys"* ]]; then ok "missing CURVE keys: clear error"; else bad "missing keys: $out"; fi
expect_line "$FAKE_LOG" "learner: keys made before the ranks start" $'\t'"net-keygen"$'\t'"--dir"$'\t'"$tmp/nokeys"
if grep -q '^srun' "$FAKE_LOG"; then bad "learner started ranks without keys"; else ok "learner: no rank starts without keys"; fi
if [ "$(stat -c %a "$tmp/nokeys" 2>/dev/null)" = 700 ]; then ok "key directory is private (0700)"
else bad "key directory $tmp/nokeys: mode $(stat -c %a "$tmp/nokeys" 2>&1)"; fi
# a loader's or evaluator's job checks for its own role's secret
rm -f "$keys/loader.secret"
if out="$("${run_env[@]}" SLURM_JOB_ID=1004 SLURM_NTASKS=1 MCIL_WAIT_ENDPOINTS_S=5 bash "$slurm/loaders.sbatch" 2>&1)"; then
  bad "loaders ran without loader.secret"
elif [[ "$out" == *"$keys/loader.secret is missing"* ]]; then ok "loaders: missing loader.secret named"; else bad "loaders without loader.secret: $out"; fi
echo "fake-key" > "$keys/loader.secret"
cat "$FAKE_LOG" >> "$all_calls" 2>/dev/null || true; : > "$FAKE_LOG"
if "${lenv[@]}" MCIL_CURVE=0 bash "$slurm/learner.sbatch" >/dev/null 2>&1 && ! grep -q curve_key_dir "$FAKE_LOG"; then
  ok "MCIL_CURVE=0: no net.curve_key_dir"; else bad "MCIL_CURVE=0 still sets keys or failed"; fi
cp "$tmp/endpoints.4" "$ep"

# loaders.sbatch: loader k feeds rank k mod 4 only
cat "$FAKE_LOG" >> "$all_calls" 2>/dev/null || true; : > "$FAKE_LOG"; touch "$tmp/learner-alive"
denv=("${run_env[@]}" SLURM_JOB_ID=1004 SLURM_JOB_NODELIST="node[05-06]" SLURM_NTASKS=6 FAKE_HOSTS="node05 node06" SLURM_NTASKS_PER_NODE=3 MCIL_LEARNER_JOBID=1003)
if out="$("${denv[@]}" bash "$slurm/loaders.sbatch" 2>&1)"; then ok "loaders.sbatch ran"; else bad "loaders.sbatch failed: $out"; fi
for k in 0 1 2 3 4 5; do
  r=$((k % 4))
  expect_line "$FAKE_LOG" "loader $k -> rank $r (tcp://10.0.0.$((r + 1)):$((5570 + r)))" \
    $'\t'"loader"$'\t'"--loader-id"$'\t'"$k"$'\t' "net.learner_ranks=1"$'\t' \
    "net.batch_endpoint=tcp://10.0.0.$((r + 1)):$((5570 + r))" "net.curve_key_dir=$keys" "replay.play_dir=$shared/data/play"
done
# a failing loader is restarted, then given up with a message
if out="$("${denv[@]}" SLURM_NTASKS=1 FAKE_MCIL_RC=1 MCIL_MAX_RESTARTS=2 MCIL_RESTART_DELAY_S=0 bash "$slurm/loaders.sbatch" 2>&1)"; then
  bad "a loader failing for ever was not reported"
elif [[ "$out" == *"loader 0 failed 3 times"* ]]; then ok "failing loader restarted twice, then reported"; else bad "failing loader: $out"; fi
# the learner requeued onto other nodes: the loaders' step restarts with the new endpoints;
# the learner job over: the loaders stop
cat "$FAKE_LOG" >> "$all_calls" 2>/dev/null || true; : > "$FAKE_LOG"
"${denv[@]}" SLURM_NTASKS=1 FAKE_MCIL_SLEEP=30 bash "$slurm/loaders.sbatch" > "$tmp/follow.out" 2>&1 &
follow=$!
sleep 1.5
sed -e 's/^MCIL_ENDPOINTS_STAMP=.*/MCIL_ENDPOINTS_STAMP=1003.1/' -e 's/10\.0\.0\.1:5570/10.0.0.9:5570/' "$tmp/endpoints.4" > "$ep.new" && mv "$ep.new" "$ep"
for _ in $(seq 40); do grep -q "10.0.0.9:5570" "$FAKE_LOG" && break; sleep 0.25; done
rm -f "$tmp/learner-alive"
for _ in $(seq 40); do kill -0 "$follow" 2>/dev/null || break; sleep 0.25; done
if kill -0 "$follow" 2>/dev/null; then bad "loaders did not stop after the learner job ended"; kill "$follow"; fi
wait "$follow" || true
expect_line "$tmp/follow.out" "requeued learner: loaders restarted" "endpoints changed (requeued)"
expect_line "$FAKE_LOG" "restarted loader 0 connects to the new rank 0 address" $'\t'"--loader-id"$'\t'"0"$'\t' "net.batch_endpoint=tcp://10.0.0.9:5570"
expect_line "$tmp/follow.out" "learner over: loaders stopped" "learner job 1003 has ended"
cp "$tmp/endpoints.4" "$ep"

# evaluators.sbatch: live evaluators take params from rank 0 and send results to the dashboard
cat "$FAKE_LOG" >> "$all_calls" 2>/dev/null || true; : > "$FAKE_LOG"; touch "$tmp/learner-alive"
if out="$("${run_env[@]}" SLURM_JOB_ID=1005 SLURM_JOB_NODELIST=node07 SLURM_NTASKS=1 FAKE_HOSTS=node07 MCIL_LEARNER_JOBID=1003 MCIL_EVALUATORS=16 \
  bash "$slurm/evaluators.sbatch" 2>&1)"; then ok "evaluators.sbatch ran"; else bad "evaluators.sbatch failed: $out"; fi
expect_line "$FAKE_LOG" "evaluator: eval --live, params from rank 0, results to the dashboard" \
  $'\t'"eval"$'\t'"--live"$'\t'"--evaluators"$'\t'"16"$'\t' "net.params_endpoint=tcp://10.0.0.1:5571" \
  "net.results_endpoint=tcp://10.0.0.1:5573" "--results"$'\t'"$shared/runs/paper/results.jsonl" $'\t'"--id"$'\t'"0"$'\t'
rm -f "$tmp/learner-alive"

# collect.sbatch and annotate.sbatch
rm -rf "$shared/data"; cat "$FAKE_LOG" >> "$all_calls" 2>/dev/null || true; : > "$FAKE_LOG"
cenv=("${run_env[@]}" SLURM_JOB_ID=1001 SLURM_JOB_NODELIST=node01 SLURM_NTASKS=1 FAKE_HOSTS=node01)
if out="$("${cenv[@]}" bash "$slurm/collect.sbatch" 2>&1)"; then ok "collect.sbatch ran"; else bad "collect.sbatch failed: $out"; fi
if grep -q "net-keygen" "$FAKE_LOG"; then bad "collect made keys (learner.sbatch does)"; else ok "collect needs no keys"; fi
expect_line "$FAKE_LOG" "collect: paper config, 32 actors" $'\t'"collect"$'\t'"--config"$'\t'"paper"$'\t' "--out"$'\t'"$shared/data/play"$'\t'"--actors"$'\t'"32"
if out="$("${cenv[@]}" bash "$slurm/annotate.sbatch" 2>&1)"; then ok "annotate.sbatch ran"; else bad "annotate.sbatch failed: $out"; fi
expect_line "$FAKE_LOG" "annotate: play -> annotations" $'\t'"annotate"$'\t' "--play"$'\t'"$shared/data/play" "--out"$'\t'"$shared/data/lang/annotations.bin"
rm -rf "$shared/data/play/.mcil-collect-done"
if out="$("${cenv[@]}" bash "$slurm/annotate.sbatch" 2>&1)"; then bad "annotate without a finished collection went on"
elif [[ "$out" == *"no finished collection"* ]]; then ok "annotate before collect: clear error"; else bad "annotate before collect: $out"; fi
cat "$FAKE_LOG" >> "$all_calls"

# ---- 4. every flag the specs pass exists in `mcil <command> --help` (with MCIL_CHECK_BIN).
# a command or flag the specs use that the binary lacks is a failure.
if [ -n "${MCIL_CHECK_BIN:-}" ] && [ ! -x "$MCIL_CHECK_BIN" ]; then
  echo "skip  flag check: $MCIL_CHECK_BIN is not built"
elif [ -n "${MCIL_CHECK_BIN:-}" ]; then
  if python3 - "$MCIL_CHECK_BIN" "$all_calls" "$MCIL_K8S_LINES" "$root" <<'PY'
import re, subprocess, sys
binary, calls, k8s = sys.argv[1:4]
runs = []
for line in open(calls):
    f = line.rstrip("\n").split("\t")
    if f[0].startswith("mcil[") and len(f) > 1: runs.append(("slurm dry run", f[1:]))
for line in open(k8s):
    f = line.rstrip("\n").split("\t")
    runs.append((f[0], f[1:]))
helps, bad, seen = {}, 0, set()
for where, argv in runs:
    cmd = argv[0]
    if cmd not in helps:
        p = subprocess.run([binary, cmd, "--help"], capture_output=True, text=True)
        helps[cmd] = set(re.findall(r"^\s+(--[a-z0-9-]+)", p.stdout, re.M)) if p.returncode == 0 and "unknown command" not in p.stderr else None
    known = helps[cmd]
    for a in argv[1:]:
        if not a.startswith("--"): continue
        key = (cmd, a)
        if key in seen: continue
        seen.add(key)
        if known is None:
            print(f"FAIL  mcil {cmd}: no such command ({where})"); bad += 1
        elif a not in known:
            print(f"FAIL  mcil {cmd} {a}: no such flag ({where})"); bad += 1
    if (cmd, None) not in seen:
        seen.add((cmd, None))
        if known is not None: print(f"ok    mcil {cmd}: its flags are in --help")
# every --config/--set combination resolves (field names, values, endpoint syntax)
root = sys.argv[4]
combos = set()
for where, argv in runs:
    cfg, sets = "paper", []
    for i, a in enumerate(argv[:-1]):
        if a == "--config": cfg = argv[i + 1]
        if a == "--set": sets.append(argv[i + 1])
    if cfg == "/etc/mcil/paper.pbtxt": cfg = root + "/configs/paper.pbtxt"
    combos.add((where, cfg, tuple(sets)))
done = set()
for where, cfg, sets in sorted(combos):
    if (cfg, sets) in done: continue
    done.add((cfg, sets))
    p = subprocess.run([binary, "config", "--config", cfg] + [x for s in sets for x in ("--set", s)], capture_output=True, text=True)
    if p.returncode != 0:
        print(f"FAIL  mcil config --config {cfg} {' '.join('--set ' + s for s in sets)} ({where}): {p.stderr.strip()}"); bad += 1
print(f"ok    {len(done)} --config/--set combinations resolve with mcil config")
sys.exit(1 if bad else 0)
PY
  then :; else bad "flags (above)"; fi
else
  echo "skip  flag check: set MCIL_CHECK_BIN=<built mcil> to check every flag against --help"
fi

if [ "$fails" -ne 0 ]; then echo "check.sh: $fails check(s) failed"; exit 1; fi
echo "check.sh: all checks passed"
