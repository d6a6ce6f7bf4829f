#!/bin/sh
# stop 29's third step, two at a time (docs/set-policy/stop29/selection-rule.md)
B=target/release/crossway
one() {
  $B train --world traffic --algo $1 --init policies/replay/s41-p0.25-s44.json \
    --ppo-episodes 64 --ppo-lr 1e-5 --ppo-iterations 150 --wave-share $2 \
    --train-flow-max-vph 2400 --ppo-collision-penalty-s $3 --val-sweep --val-window-s 600 \
    --val-length-weight 0.01 --ppo-eval-every 5 --ppo-replay-failed-waves $4 --seed $5 \
    --threads 1 --no-progress --out policies/replay/s44-$1-w$2-c$3-p$4-s$5.json > policies/replay/s44-$1-w$2-c$3-p$4-s$5.train.log 2>&1
}
(one ma-ppo 0.5 500 0.5 48; one ma-ppo 0.8 200 0.25 50) &
(one ma-ppo 0.5 500 0.5 49; one ppo 0.5 500 0.5 51) &
wait
echo all done
