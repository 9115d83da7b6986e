#!/usr/bin/env bash
# batches per second per loader core (`mcil loader`, one process pinned to one core, feeding a
# `mcil batch-sink` that takes batches as fast as they come) against what the learner consumes
# (`mcil learn` in-process on the same data: steps/s x datasets per step). Run by hand; results
# in BENCHMARKS.md ("Loaders").
#
#   bench/replay/loader_bench.sh BUILD_DIR PLAY_DIR ANNOTATIONS [BATCHES] [LEARN_STEPS] [--set k=v ...]
set -euo pipefail
build=${1:?build dir}; play=${2:?play dir}; ann=${3:?annotation file}
batches=${4:-3000}; steps=${5:-60}
shift $(( $# < 5 ? $# : 5 ))
sets=("$@")
mcil=$build/mcil
tmp=$(mktemp -d /tmp/mcil-loader-bench.XXXXXX)
ep=ipc://$tmp/batches
trap 'kill $sink 2>/dev/null || true; rm -rf "$tmp"' EXIT
cores=$(nproc)
core=$(( cores - 1 ))

"$mcil" batch-sink --for 0 --every 100 --set net.batch_endpoint=$ep "${sets[@]}" > "$tmp/sink.log" 2>&1 &
sink=$!
sleep 0.5
taskset -c $core "$mcil" loader --loader-id 1 --play "$play" --annotations "$ann" --max-batches "$batches" --every 0 \
  --set net.batch_endpoint=$ep "${sets[@]}" 2>"$tmp/loader.err" | tee "$tmp/loader.out"
kill -INT $sink; wait $sink || true
tail -1 "$tmp/sink.log"
per_cpu=$(sed -n 's/.*(\([0-9.]*\) batches per cpu-second).*/\1/p' "$tmp/loader.out")

# the learner on the same data, in-process batches, every core
"$mcil" learn --play "$play" --annotations "$ann" --checkpoint-dir "$tmp/ck" --steps "$steps" \
  --checkpoint-every 100000 --log-every $(( steps / 3 )) "${sets[@]}" > "$tmp/learn.log" 2>&1
datasets=$(head -1 "$tmp/ck/metrics.tsv" | tr '\t' '\n' | grep -c '^nll_')
# steps/s between the first and the last log row (setup and the first period's warm-up left out)
read -r sps data_ms < <(awk -F'\t' 'NR==1{for(i=1;i<=NF;i++){if($i=="seconds")s=i; if($i=="data_ms")d=i}}
  NR==2{s0=$1; t0=$s} NR>2{s1=$1; t1=$s; dm=$d} END{printf "%.3f %.2f\n", (s1-s0)/(t1-t0), dm}' "$tmp/ck/metrics.tsv")
consume=$(awk -v s="$sps" -v k="$datasets" 'BEGIN{printf "%.2f", s*k}')
ratio=$(awk -v a="$per_cpu" -v b="$consume" 'BEGIN{printf "%.1f", a/b}')
echo "learner: $sps steps/s x $datasets datasets = $consume batches/s consumed (in-process build ${data_ms} ms/step)"
echo "one loader core: $per_cpu batches/cpu-second = ${ratio}x the learner's consumption"
