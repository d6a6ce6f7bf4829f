#!/bin/sh
# Rule 1' of stop 28's fourth step: validation seeds 1,000,001-1,000,004, 300-3300 veh/h.
# usage: run.sh  (from the repository root; PATH holds the rule's crossway; W: the run files)
set -e
O=docs/set-policy/stop28/validation4
W=${W:-/work/wt-train/policies/lowflow}
F=300,600,900,1200,1500,1800,2100,2400,2700,3000,3300
for s in 1000001 1000002 1000003 1000004; do
  crossway traffic --controller vics --controller supervised:policy --policy policies/traffic.json --seed $s --warmup-s 120 --window-s 3600 --flow $F --threads 2 --json $O/stage9-s$s.json > /dev/null 2>&1
  for n in ma-ppo-w0.8-s34 ma-ppo-w0.8-s35 ppo-w0.95-s36 ma-ppo-w0.95-s37; do
    crossway traffic --controller supervised:policy --policy $W/waves-$n.json --seed $s --warmup-s 120 --window-s 3600 --flow $F --threads 2 --json $O/$n-s$s.json > /dev/null 2>&1
  done
done
echo done
