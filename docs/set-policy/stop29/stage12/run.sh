#!/bin/sh
# Test figures of stage 12 (policies/traffic.json since stop 29), measured after the choice.
# usage: sh docs/set-policy/stop29/stage12/run.sh   (from the repository root)
set -e
B=${B:-target/release/crossway}
O=docs/set-policy/stop29/stage12
P=policies/traffic.json
$B traffic --controller policy --controller supervised:policy --policy $P --threads 2 --json $O/sweep.json > $O/sweep.txt 2>&1
python3 docs/set-policy/stop28/against-baselines.py docs/traffic/sweep.json $O/sweep.json > $O/against-baselines.txt
$B eval --controller policy --controller supervised:policy --policy $P --threads 2 > $O/eval-test.txt 2>&1
$B eval --controller policy --controller supervised:policy --policy $P --threads 2 --episodes 10000 > $O/eval-10k.txt 2>&1
F=300,600,900,1200,1500,1800,2100,2400,2700,3000,3300,3600,3900,4200,4500,4800
for s in 2 3 4 5; do
  $B traffic --controller supervised:policy --controller policy --controller overpass --policy $P --seed $s --flow $F --threads 2 --json docs/set-policy/stop29/seeds/stage12-s$s.json > docs/set-policy/stop29/seeds/stage12-s$s.txt 2>&1
done
$B traffic --controller supervised:policy --policy $P --flow 1800,3000,3600,4200,4800 --window-s 36000 --threads 2 --json $O/supervised-10h.json > $O/supervised-10h.txt 2>&1
echo done
