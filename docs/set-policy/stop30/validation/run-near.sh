#!/bin/sh
# Rule 6 of stop 30 for one file: the supervised policy near capacity on validation seeds
# 1,000,013-1,000,016 (one hour, 120 s warm-up), with the overpass beside for the record.
# usage: run-near.sh NAME FILE   (from the repository root; PATH holds the rule's crossway)
set -e
N=$1; F=$2
V=docs/set-policy/stop30/validation
for s in 1000013 1000014 1000015 1000016; do
  crossway traffic --controller supervised:policy --controller overpass --policy $F --seed $s --warmup-s 120 --window-s 3600 --flow 5100,5400,5700 --threads 2 --json $V/near-$N-s$s.json > /dev/null 2>&1
done
echo done $N
