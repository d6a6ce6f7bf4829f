#!/bin/sh
# Test figures of one set-policy file of stop 29, measured after its choice: the baselines'
# sweep (seed 1), the paper's test set and 10,000 test episodes, four more test seeds (2-5)
# and ten hours at five flows. Outputs in docs/set-policy/stop29/NAME/ and seeds/NAME-s*.
# usage: sh docs/set-policy/stop29/test-figures.sh NAME FILE   (from the repository root)
#   stage 11: sh docs/set-policy/stop29/test-figures.sh stage11 policies/traffic-stage11.json
#   stage 12: sh docs/set-policy/stop29/test-figures.sh stage12 policies/traffic.json
set -e
N=$1; P=$2
B=${B:-target/release/crossway}
D=${D:-docs/set-policy/stop29}
O=$D/$N
mkdir -p $O $D/seeds
$B traffic --controller policy --controller supervised:policy --policy $P --threads 2 --json $O/sweep.json > $O/sweep.txt 2>&1
python3 docs/set-policy/stop28/against-baselines.py docs/traffic/sweep.json $O/sweep.json > $O/against-baselines.txt
$B eval --controller policy --controller supervised:policy --policy $P --threads 2 > $O/eval-test.txt 2>&1
$B eval --controller policy --controller supervised:policy --policy $P --threads 2 --episodes 10000 > $O/eval-10k.txt 2>&1
F=300,600,900,1200,1500,1800,2100,2400,2700,3000,3300,3600,3900,4200,4500,4800
for s in 2 3 4 5; do
  $B traffic --controller supervised:policy --controller policy --controller overpass --policy $P --seed $s --flow $F --threads 2 --json $D/seeds/$N-s$s.json > $D/seeds/$N-s$s.txt 2>&1
done
$B traffic --controller supervised:policy --policy $P --flow 1800,3000,3600,4200,4800 --window-s 36000 --threads 2 --json $O/supervised-10h.json > $O/supervised-10h.txt 2>&1
echo done
