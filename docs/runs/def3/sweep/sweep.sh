#!/bin/bash
# eval-setting sweep on one checkpoint: Multi-18 test, 10 ep/task, eval seeds 100/303/505.
# usage: sweep.sh CKPT OUTDIR "name:--set a=b --set c=d" ...
ck=$1; out=$2; shift 2
mkdir -p $out
for spec in "$@"; do
  name=${spec%%:*}; sets=${spec#*:}
  for s in 100 303 505; do
    build/mcil eval --checkpoint $ck --episodes-per-task 10 --evaluators 2 --seed $s $sets \
      --results $out/$name-$s.jsonl > $out/$name-$s.log 2>&1
    echo "$name seed $s: $(grep -i -m1 'multi18\|Multi-18' $out/$name-$s.log | tail -1)  load $(cut -d' ' -f1 /proc/loadavg)"
  done
done
