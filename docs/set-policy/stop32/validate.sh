#!/bin/sh
# Stop 32's readout for one file, on validation seeds only (docs/set-policy/stop32/selection-rule.md):
# 10,000 validation waves bare (rule 1), the guard and the low flows (stop 29's run-rest.sh:
# rules 4 and 5), near capacity (stop 30's run-near.sh: rule 6).
# usage: sh docs/set-policy/stop32/validate.sh NAME FILE   (from the repository root; PATH
# holds the rule's crossway). Then: python3 docs/set-policy/stop29/validation/score.py NAME,
# python3 docs/set-policy/stop30/validation/score-near.py --ref c32N NAME.
set -e
N=$1; F=$2
D=docs/set-policy/stop32/validation
mkdir -p $D
crossway eval --controller policy --policy $F --first-seed 1010000 --episodes 10000 --threads 1 > $D/waves10k-$N.txt 2>&1
sh docs/set-policy/stop29/validation/run-rest.sh $N $F
sh docs/set-policy/stop30/validation/run-near.sh $N $F
echo validated $N
