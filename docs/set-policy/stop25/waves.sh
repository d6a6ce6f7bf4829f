#!/bin/sh
# The wave-heavy MA-PPO seeds 44-46 (selection-rule.md, item 2), after the wide stage 1 ended
cd /work/wt-train
while pgrep -f "out policies/wide/vbc-wide-s3.json" > /dev/null; do sleep 5; done
for s in 44 45 46; do
n=ft4-mappo-p1000-w90-s$s
nice -n 10 /tmp/crossway-5665b4f train --world traffic --algo ma-ppo --init policies/traffic.json \
  --ppo-episodes 64 --ppo-lr 1e-5 --ppo-iterations 300 --wave-share 0.9 \
  --ppo-collision-penalty-s 1000 --val-sweep --val-window-s 600 --val-length-weight 0.01 \
  --ppo-eval-every 5 --seed $s --threads 1 --no-progress --out policies/ft4/$n.json > policies/ft4/$n.train.log 2>&1
done
