#!/bin/sh
# LangLfP vs TransferLangLfP on Multi-18 with the test and the OOD-syn instructions (the paper's
# Table 2), several eval seeds each, then a table of the totals.
#   evaluator/ood_syn_compare.sh LANGLFP_CKPT TRANSFER_CKPT OUT_DIR [SEEDS]
# e.g. evaluator/ood_syn_compare.sh runs/default/ckpt/ckpt-000028000.ckpt \
#        runs/transfer4h/ckpt/ckpt-000028000.ckpt runs/ood6 "100 303 404"
# MCIL (default build/mcil), EPISODES (per task, default 10), EVALUATORS (default 2).
set -eu
[ $# -ge 3 ] || { sed -n '2,7p' "$0"; exit 2; }
LANG_CKPT=$1 TRANSFER_CKPT=$2 OUT=$3 SEEDS=${4:-"100 303 404"}
MCIL=${MCIL:-build/mcil} EPISODES=${EPISODES:-10} EVALUATORS=${EVALUATORS:-2}
mkdir -p "$OUT"
for seed in $SEEDS; do
  for set in test ood_syn; do
    for m in langlfp transfer; do
      if [ $m = langlfp ]; then cfg=cpu ckpt=$LANG_CKPT; else cfg=transfer ckpt=$TRANSFER_CKPT; fi
      rm -f "$OUT/$m-$set-$seed.jsonl"
      "$MCIL" eval --config $cfg --checkpoint "$ckpt" --instructions $set --episodes-per-task "$EPISODES" \
        --evaluators "$EVALUATORS" --set eval.seed="$seed" --results "$OUT/$m-$set-$seed.jsonl" > "$OUT/$m-$set-$seed.txt" 2>&1
    done
  done
done
echo "| method | Multi-18, test instructions | Multi-18, OOD-syn |"
echo "|---|---|---|"
for m in langlfp transfer; do
  row="| $m"
  for set in test ood_syn; do
    # "Multi-18   32.8%   59/180 ..." in each table: sum the successes and episodes over seeds
    row="$row | $(cat "$OUT"/$m-$set-*.txt | awk '/^Multi-18/ { split($3, a, "/"); s += a[1]; n += a[2]; per = per sep $2; sep = " / " }
      END { printf "%d/%d = %.1f%% (%s)", s, n, 100 * s / n, per }')"
  done
  echo "$row |"
done
