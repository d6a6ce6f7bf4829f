#!/bin/sh
# Stop 31's rules 1-6 for one file, on validation seeds only (docs/set-policy/stop31/selection-rule.md).
# usage: sh docs/set-policy/stop31/validate.sh NAME FILE   (from the repository root; PATH holds
# the rule's crossway). Then: python3 docs/set-policy/stop29/validation/score.py NAME (rules 3-5),
# python3 docs/set-policy/stop30/validation/score-near.py --ref stage13 NAME (rule 6).
set -e
N=$1; F=$2
D=docs/set-policy/stop31/validation
crossway eval --controller policy --policy $F --first-seed 1010000 --episodes 10000 --threads 2 > $D/waves10k-$N.txt 2>&1
OUT=$D/long sh docs/set-policy/stop22/validation/run.sh $N $F
sh docs/set-policy/stop29/validation/run-rest.sh $N $F
sh docs/set-policy/stop30/validation/run-near.sh $N $F
echo validated $N
