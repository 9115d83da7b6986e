#!/usr/bin/env bash
# The paper's comparisons in one command (issue 15): trains and evaluates every cell of
#   Table 1  the methods (LangBC, Restricted LangLfP, LfP, LangLfP = cpu, TransferLangLfP, MCIL;
#            3 training seeds for cpu and transfer, 1 for the others) on the standard benchmark,
#   Table 2  OOD-syn (synonyms outside the training grammar) for the LangLfP and Transfer runs,
#   Fig. 15  how much language: LangLfP on 250 / 1k / 5k / 10k / all annotated windows,
#   Fig. 12  ours: neutral starts against starts after another task (`mcil eval --starts after_task`:
#            the arm where another task's scripted skill left it; our demonstrations start at the
#            neutral pose, so the paper's demonstration starts would be neutral too) for LangBC and LangLfP,
# then writes a markdown page (default docs/paper-tables.md) of our numbers beside the paper's,
# with each cell's command, seeds and 95% interval (bench/results/paper_tables.py).
#
#   bench/results/paper_tables.sh [--dry-run] [--only PATTERN] [--out FILE]
#     --dry-run       list the cells, their commands and estimated wall time; run nothing
#     --only PATTERN  run only the cells whose name matches PATTERN (grep -E), e.g. 'table1/cpu',
#                     'ood|starts', 'lang/'; the page is still written from every cell's results
#     --out FILE      the page to write (default docs/paper-tables.md)
#
# A cell whose results exist is skipped (a training cell: its results.summary.json of the full
# 36,000 steps), so a stopped run resumes where it stopped: `mcil run` resumes training from the
# run directory's checkpoints. Each cell's output is appended to a .log in its run directory.
# Ctrl-C: the current `mcil run` ends training with a checkpoint and evaluates it (that cell is
# not counted as done), then the script stops. Training cells use deploy/run-local.sh (which
# builds build/mcil if needed); the evaluation cells need a training cell's checkpoint.
# Seed k of a method: --set collect.seed=k --set train.seed=k --set model.seed=k and the per-seed
# play, annotations (and demos) data/play-seedk, data/lang-seedk/annotations.bin,
# data/demos-seedk; seed 1 is the default data (collect seed 1, train and model seed 0), as the
# runs of docs/runs/README.md. Wall times are for the 2-core dev box with nothing else running.
set -euo pipefail
cd "$(dirname "$0")/../.."

readonly PY=/usr/bin/python3
readonly TABLES=bench/results/paper_tables.py
readonly MCIL=build/mcil
readonly TRAIN_STEPS=36000         # configs/cpu.pbtxt train.steps, inherited by every method config
readonly EVAL_SEEDS="100 303 404 505 606"  # the standard benchmark's (evaluator/benchmark.h)
readonly NEW_RUN_MINUTES=120       # a budget no method reaches before its 36,000 steps

dry_run=0
only=""
out=docs/paper-tables.md
while [ $# -gt 0 ]; do
  case "$1" in
    --dry-run) dry_run=1 ;;
    --only) [ $# -ge 2 ] || { echo "paper_tables: --only needs a PATTERN" >&2; exit 2; }; only=$2; shift ;;
    --out) [ $# -ge 2 ] || { echo "paper_tables: --out needs a FILE" >&2; exit 2; }; out=$2; shift ;;
    -h|--help) sed -n '2,28p' "$0"; exit 0 ;;
    *) echo "paper_tables: unknown argument '$1' (--dry-run, --only PATTERN, --out FILE; --help)" >&2; exit 2 ;;
  esac
  shift
done

# ---- the cells: name, group, label, seed, variant, results file, neutral/test base, log, minutes, command
names=() groups=() labels=() seeds=() variants=() results=() bases=() logs=() minutes=() commands=()

add_cell() {
  names+=("$1") groups+=("$2") labels+=("$3") seeds+=("$4") variants+=("$5")
  results+=("$6") bases+=("$7") logs+=("$8") minutes+=("$9") commands+=("${10}")
}

# the run directory of a method's seed; the cpu seeds are the default's runs in docs/runs/README.md
# (pr512-S: README Results)
run_dir() {
  local method=$1 seed=$2
  case "$method/$seed" in
    cpu/*) echo "runs/pr512-$seed" ;;
    *) echo "runs/${method}36-$seed" ;;
  esac
}

# the --set flags of training seed k (seed 1: the defaults)
seed_flags() {
  local seed=$1 demos=$2
  [ "$seed" = 1 ] && return 0
  local f="--set collect.seed=$seed --set train.seed=$seed --set model.seed=$seed"
  f="$f --set replay.play_dir=data/play-seed$seed --set replay.annotations=data/lang-seed$seed/annotations.bin"
  [ "$demos" = 1 ] && f="$f --set replay.demo_dir=data/demos-seed$seed"
  echo "$f"
}

# a training cell: `mcil run` of a method config and seed, ending with the standard benchmark
add_train() {
  local method=$1 label=$2 seed=$3 mins=$4 demos=$5
  local dir cmd
  dir=$(run_dir "$method" "$seed")
  cmd="./deploy/run-local.sh"
  [ "$method" = cpu ] || cmd="$cmd --config $method"
  cmd="$cmd --dir $dir --dashboard plain"
  # every method to the same 36,000 steps: the default's 45-minute budget stopped pr512-1 and
  # pr512-2 at 35,746 and 35,304 steps, which this command resumes to 36,000 and scores again
  cmd="$cmd --minutes $NEW_RUN_MINUTES"
  local sf
  sf=$(seed_flags "$seed" "$demos")
  [ -n "$sf" ] && cmd="$cmd $sf"
  # TransferLangLfP and MCIL embed with the pretrained encoder (a no-op when it is there)
  case "$method" in transfer|mcil) cmd="./deploy/fetch-encoder.sh; $cmd" ;; esac
  add_cell "table1/$method/s$seed" table1 "$label" "$seed" "" "$dir/results.summary.json" "" "$dir/run.log" "$mins" "$cmd"
}

# an evaluation cell: Multi-18 of a training cell's checkpoint over the five eval seeds, into
# <run dir>/STEM.jsonl
add_multi18() {
  local group=$1 method=$2 label=$3 seed=$4 instructions=$5 starts=$6 stem=$7 mins=$8
  local dir
  dir=$(run_dir "$method" "$seed")
  add_cell "$group/$method/s$seed" "$group" "$label" "$seed" "$stem" "$dir/$stem.jsonl" "$dir/results.summary.json" \
    "$dir/$stem.log" "$mins" "multi18_cell $dir $method $instructions $starts $dir/$stem"
}

add_train langbc "LangBC" 1 30 1
add_train restricted "Restricted LangLfP" 1 50 1
add_train lfp "LfP" 1 30 0
for s in 1 2 3; do add_train cpu "LangLfP" "$s" 50 0; done
for s in 1 2 3; do add_train transfer "TransferLangLfP" "$s" 55 0; done
add_train mcil "MCIL" 1 90 1
for s in 1 2 3; do add_multi18 ood cpu "LangLfP" "$s" ood_syn neutral ood_syn 3; done
for s in 1 2 3; do add_multi18 ood transfer "TransferLangLfP" "$s" ood_syn neutral ood_syn 3; done
for n in 250 1000 5000 10000; do
  case $n in 1000) tag=1k ;; 5000) tag=5k ;; 10000) tag=10k ;; *) tag=$n ;; esac
  dir="runs/lang$tag-1"
  add_cell "lang/$tag" lang "LangLfP" 1 "$n" "$dir/results.summary.json" "" "$dir/run.log" 50 \
    "./deploy/run-local.sh --dir $dir --dashboard plain --minutes $NEW_RUN_MINUTES --set train.max_annotations=$n"
done
# "all" annotated windows is table1/cpu/s1 (runs/pr512-1): the page takes it from there.
# each after_task episode first runs another task's scripted skill (up to 300 steps) in the evaluator
add_multi18 starts langbc "LangBC" 1 test after_task starts-after_task 6
add_multi18 starts cpu "LangLfP" 1 test after_task starts-after_task 6

# ---- running them

# `mcil eval` of Multi-18 for one eval seed after another into DIR/NAME-s<seed>.jsonl (each
# skipped when there), then all of them into DIR/NAME.jsonl, the cell's results file.
multi18_cell() {
  local dir=$1 method=$2 instructions=$3 starts=$4 name=$5
  local ckpt s f
  ckpt=$("$PY" "$TABLES" checkpoint "$dir/results.summary.json")
  local parts=()
  for s in $EVAL_SEEDS; do
    f="$name-s$s.jsonl"
    parts+=("$f")
    if [ -e "$f" ]; then
      echo "paper_tables: $f exists, kept"
      continue
    fi
    echo "+ $MCIL eval --config $method --checkpoint $ckpt --instructions $instructions --starts $starts --episodes-per-task 10 --seed $s --results $f"
    "$MCIL" eval --config "$method" --checkpoint "$ckpt" --instructions "$instructions" --starts "$starts" \
      --episodes-per-task 10 --seed "$s" --results "$f"
  done
  cat "${parts[@]}" > "$name.jsonl.part"
  mv "$name.jsonl.part" "$name.jsonl"
}

# how an evaluation cell reads in a listing: the mcil command each eval seed runs
describe() {
  local cmd=$1
  case "$cmd" in
    multi18_cell\ *)
      local dir method instructions starts name
      read -r _ dir method instructions starts name <<<"$cmd"
      echo "for S in $EVAL_SEEDS: $MCIL eval --config $method --checkpoint <the checkpoint of $dir/results.summary.json>" \
        "--instructions $instructions --starts $starts --episodes-per-task 10 --seed S --results $name-sS.jsonl;" \
        "then cat them > $name.jsonl"
      ;;
    *) echo "$cmd" ;;
  esac
}

# whether cell i's results exist (a training cell: a summary of the full TRAIN_STEPS)
cell_done() {
  local i=$1
  if [ "${groups[$i]}" = table1 ] || [ "${groups[$i]}" = lang ]; then
    "$PY" "$TABLES" finished "${results[$i]}" "$TRAIN_STEPS"
  else
    [ -e "${results[$i]}" ]
  fi
}

# a `mcil run` already running (by hand, or another copy of this script): a second one would
# share its ports (net.*_endpoint) and, in the same directory, its checkpoints
running_run() {
  pgrep -af 'mcil run( |$)' || true
}

interrupted=0
trap 'interrupted=1' INT
current=""
trap '[ -z "$current" ] || echo "paper_tables: stopped in cell $current; rerun the same command to resume (finished cells are skipped)" >&2' EXIT

total=${#names[@]}
minutes_left=0
ran=0
for i in "${!names[@]}"; do
  k=$((i + 1))
  line="cell $k/$total: ${names[$i]} (${labels[$i]}, seed ${seeds[$i]}${variants[$i]:+, ${variants[$i]}})"
  if [ -n "$only" ] && ! grep -qE -- "$only" <<<"${names[$i]}"; then
    echo "$line (not selected by --only)"
    continue
  fi
  if cell_done "$i"; then
    echo "$line (skipped: results exist: ${results[$i]})"
    continue
  fi
  minutes_left=$((minutes_left + minutes[i]))
  if [ "$dry_run" = 1 ]; then
    echo "$line: ~${minutes[$i]} min, results ${results[$i]}"
    echo "    $(describe "${commands[$i]}")"
    continue
  fi
  if [ -n "${bases[$i]}" ] && [ ! -e "${bases[$i]}" ]; then
    echo "paper_tables: cell ${names[$i]} evaluates the checkpoint named in ${bases[$i]}, which does not exist yet:" \
      "run its training cell first" >&2
    exit 1
  fi
  others=$(running_run)
  if [ -n "$others" ] && [ -z "${bases[$i]}" ]; then
    echo "paper_tables: a mcil run is running already; cell ${names[$i]} would share its ports. Wait for it:" >&2
    echo "$others" >&2
    exit 1
  fi
  [ -z "$others" ] || echo "paper_tables: warning: a mcil run is running beside this evaluation (slower, same results)" >&2
  echo "$line: running, ~${minutes[$i]} min, output in ${logs[$i]}"
  echo "    $(describe "${commands[$i]}")"
  current=${names[$i]}
  mkdir -p "$(dirname "${logs[$i]}")"
  # tee -i: a Ctrl-C lets `mcil run` finish its checkpoint and evaluation with its output logged
  eval "${commands[$i]}" 2>&1 | tee -ia "${logs[$i]}"
  current=""
  ran=$((ran + 1))
  if [ "$interrupted" = 1 ]; then
    echo "paper_tables: interrupted after cell ${names[$i]}; rerun the same command to resume" >&2
    exit 130
  fi
done

if [ "$dry_run" = 1 ]; then
  echo "to run: ~$minutes_left min ($((minutes_left / 60)) h $((minutes_left % 60)) min) on the 2-core box; nothing was run"
  exit 0
fi
echo "paper_tables: $ran cell(s) run"

# ---- the page
manifest=$(mktemp)
trap 'rm -f "$manifest"' EXIT
for i in "${!names[@]}"; do
  printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "${names[$i]}" "${groups[$i]}" "${labels[$i]}" "${seeds[$i]}" \
    "${variants[$i]}" "${results[$i]}" "${bases[$i]}" "$(describe "${commands[$i]}")" "${minutes[$i]}" "${logs[$i]}"
done > "$manifest"

# the Chain-N chart of the finished Table 1 cells (evaluator/plots.py); Fig. 15 has its table
# only, no chart yet (issue 15)
charts=()
runs=()
for i in "${!names[@]}"; do
  [ "${groups[$i]}" = table1 ] && [ -e "${results[$i]}" ] && runs+=("$(dirname "${results[$i]}"):${labels[$i]} s${seeds[$i]}")
done
if [ ${#runs[@]} -gt 0 ]; then
  chart="${out%.md}-chains.png"
  if "$PY" evaluator/plots.py chains --out "$chart" "${runs[@]}"; then
    charts+=("$chart")
  else
    echo "paper_tables: evaluator/plots.py chains failed (above); the page is written without its chart" >&2
  fi
fi

invocation="bench/results/paper_tables.sh"
[ -n "$only" ] && invocation="$invocation --only '$only'"
[ "$out" = docs/paper-tables.md ] || invocation="$invocation --out $out"
"$PY" "$TABLES" write "$manifest" "$out" "$invocation" "${charts[@]}"
