#!/bin/sh
cd /work/wt-replay
B=target/release/crossway
one() {
  $B train --world traffic --algo ma-ppo --init policies/replay/lf6-s56-p0.25-w60-s62.json \
    --ppo-episodes 64 --ppo-lr 1e-5 --ppo-iterations 150 --wave-share 0.8 \
    --train-flow-max-vph 2400 --ppo-collision-penalty-s 500 --val-sweep --val-window-s 600 \
    --val-length-weight 0.01 --val-waves 10000 --ppo-eval-every 5 \
    --ppo-replay-failed-waves 0.25 --ppo-val-low-flow-weight-s $1 --seed $2 --threads 1 \
    --no-progress --out /tmp/run7/lf7-s62-w$1-s$2.json > /tmp/run7/lf7-s62-w$1-s$2.train.log 2>&1
}
one 60 64 &
one 30 65 &
wait
echo all done
