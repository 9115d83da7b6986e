#!/bin/sh
# training throughput of our MCIL step vs the PyTorch reference of the same model, same batch,
# 2 threads each, for cpu and paper sizes, state and 64x64 pixel inputs. prints a markdown table.
#   bench/model/run_vs_torch.sh [BUILD_DIR]     (default build-model; builds bench_model_train)
#   THREADS=1 bench/model/run_vs_torch.sh       (thread count for both; default 2)
#   QUICK=1 ...                                 (fewer iterations: for a loaded machine)
#   RUNS="cpu:pixels:3:1:0 paper:state:1:1:8" ... (size:obs:iters:warmup:batch, batch 0 = config's)
#   ROUNDS=2 ...                                (interleaved ours/torch rounds per row; default 2)
# PyTorch runs on OpenBLAS (libopenblas0-openmp): the OPENBLAS_CORETYPE/L2_SIZE overrides that
# some environments set are removed, as they select slow kernels.
set -eu
cd "$(dirname "$0")/../.."
BUILD=${1:-build-model}
cmake --build "$BUILD" --target bench_model_train -j2 >/dev/null
THREADS=${THREADS:-2}
export OMP_NUM_THREADS=$THREADS
PY="env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /usr/bin/python3"
$PY -c "import torch, time; torch.set_num_threads($THREADS); a=torch.randn(1024,1024); b=a@a; t=time.time(); [a@a for _ in range(20)]; print('torch 1024^2 matmul: %.0f GFLOP/s' % (20*2*1024**3/(time.time()-t)/1e9))"
echo "threads: $THREADS each; load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "| size | obs | B x T x datasets | round | ours frames/s | torch frames/s | ours/torch |"
echo "|---|---|---|---|---|---|---|"
# size:obs:iters:warmup:batch (batch 0: the config's). each row runs ROUNDS times interleaved
# (ours, torch, ours, torch, ...) so that a load change on a shared machine hits both sides.
RUNS=${RUNS:-"cpu:state:10:2:0 cpu:pixels:5:1:0 paper:state:2:1:0 paper:pixels:2:1:0"}
[ "${QUICK:-0}" = 1 ] && RUNS="cpu:state:3:1:0 cpu:pixels:2:1:0 paper:state:1:1:0 paper:pixels:1:1:0"
ROUNDS=${ROUNDS:-2}
for cfg in $RUNS; do
  cfg=$(echo "$cfg" | tr ':' ' ')
  set -- $cfg
  r=1
  while [ "$r" -le "$ROUNDS" ]; do
    ours=$("$BUILD"/bench/model/bench_model_train --size "$1" --obs "$2" --iters "$3" --warmup "$4" --batch "$5")
    theirs=$($PY bench/model/torch_bench.py --size "$1" --obs "$2" --iters "$3" --warmup "$4" --threads "$THREADS" --batch "$5")
    echo "$ours" >&2
    echo "$theirs" >&2
    fo=$(echo "$ours" | sed 's/.*frames_per_s=\([0-9.]*\).*/\1/')
    ft=$(echo "$theirs" | sed 's/.*frames_per_s=\([0-9.]*\).*/\1/')
    bt=$(echo "$ours" | sed 's/.* B=\([0-9]*\) T=\([0-9]*\) datasets=\([0-9]*\).*/\1 x \2 x \3/')
    echo "| $1 | $2 | $bt | $r | $fo | $ft | $(echo "$fo $ft" | awk '{printf "%.2f", $1/$2}') |"
    r=$((r + 1))
  done
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
