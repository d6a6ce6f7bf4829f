#!/bin/sh
# Rules 3 and 4 of stop 29 for one file: the guard and the low flows on validation seeds
# 1,000,001-1,000,004 (bare runs beside, for the record).
# usage: run-rest.sh NAME FILE   (from the repository root; PATH holds the rule's crossway)
set -e
N=$1; F=$2
V=docs/set-policy/stop29/validation
crossway traffic --controller supervised:policy --policy $F --seed 1000000 --warmup-s 120 --window-s 600 --flow 5100,5400,5700,6000 --threads 2 --json $V/cap-$N.json > /dev/null 2>&1
for s in 1000001 1000002 1000003 1000004; do
  crossway traffic --controller policy --controller supervised:policy --policy $F --seed $s --warmup-s 120 --window-s 3600 --flow 300,600,900,1200,1500,1800,2100,2400,2700,3000,3300 --threads 2 --json docs/set-policy/stop29/validation4/$N-s$s.json > /dev/null 2>&1
done
echo done $N
