#!/bin/sh
# usage: figures.sh FILE OUT  -- the test-set figures of a set-policy file (docs/set-policy.md):
# the baselines' sweep (seed 1, 300 s warm-up, 3600 s windows), ten hours at five flows
# supervised, the paper's test set and 10,000 test episodes; B is the crossway binary.
set -e
B=${B:-crossway}
F=$1; O=$2
mkdir -p $O
$B traffic --controller policy --controller supervised:policy --policy $F --threads 2 \
  --json $O/sweep.json --plot $O > $O/sweep.txt 2>&1
$B traffic --controller supervised:policy --policy $F --flow 1800,3000,3600,4200,4800 \
  --window-s 36000 --threads 2 --json $O/supervised-10h.json > $O/supervised-10h.txt 2>&1
$B eval --controller policy --controller supervised:policy --policy $F --threads 2 > $O/paper-test.txt 2>&1
$B eval --controller policy --controller supervised:policy --policy $F --episodes 10000 \
  --first-seed 2000000 --threads 2 > $O/paper-10000.txt 2>&1
echo done $O
