#!/bin/sh
# usage: big-batch.sh SEED -- the four times larger batch from the shipped file (selection-rule.md, item 3)
cd /work/wt-train
s=$1
n=ft4-ppo-e256-s$s
nice -n 10 /tmp/crossway-5665b4f train --world traffic --algo ppo --init policies/traffic.json \
  --ppo-episodes 256 --ppo-lr 2e-5 --ppo-iterations 150 --wave-share 0.8 \
  --ppo-collision-penalty-s 500 --val-sweep --val-window-s 600 --val-length-weight 0.01 \
  --ppo-eval-every 5 --seed $s --threads 1 --no-progress --out policies/ft4/$n.json > policies/ft4/$n.train.log 2>&1
