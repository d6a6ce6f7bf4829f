#!/bin/sh
# stop 29's fourth step, two at a time (docs/set-policy/stop29/selection-rule.md)
B=target/release/crossway
one() {
  $B train --world traffic --algo ma-ppo --init $1 --ppo-episodes 64 --ppo-lr 1e-5 \
    --ppo-iterations 150 --wave-share 0.8 --train-flow-max-vph 2400 \
    --ppo-collision-penalty-s 500 --val-sweep --val-window-s 600 --val-length-weight 0.01 \
    --ppo-eval-every 5 --ppo-replay-failed-waves 0.25 --ppo-val-low-flow-weight-s $2 \
    --seed $3 --threads 1 --no-progress --out policies/replay/$4.json > policies/replay/$4.train.log 2>&1
}
(one policies/traffic.json 10 52 lf-stage10-w10-s52; one policies/replay/s41-p0.25-s44.json 10 54 lf-s44-w10-s54) &
(one policies/traffic.json 10 53 lf-stage10-w10-s53; one policies/replay/s41-p0.25-s44.json 30 55 lf-s44-w30-s55) &
wait
echo all done
