#!/bin/sh
# usage: run.sh NAME FILE  -- long validation (validation seeds only)
set -e
B=crossway
N=$1; F=$2; O=${OUT:-.}
$B traffic --controller policy --controller supervised:policy --policy $F --seed 1000000 --warmup-s 120 --window-s 600 --flow 600,1200,1800,2400,3000,3600,4200,4800 --threads 2 --json $O/val-$N.json > $O/val-$N.txt 2>&1
$B eval --controller policy --controller supervised:policy --policy $F --first-seed 1000000 --episodes 1000 --threads 2 > $O/val-$N-waves.txt 2>&1
echo done $N
