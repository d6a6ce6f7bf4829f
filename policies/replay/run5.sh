#!/bin/sh
# stop 29's fifth step, two at a time (docs/set-policy/stop29/selection-rule.md)
B=target/release/crossway
one() {
  $B train --world traffic --algo ma-ppo --init $1 --ppo-episodes 64 --ppo-lr 1e-5 \
    --ppo-iterations 150 --wave-share 0.8 --train-flow-max-vph 2400 \
    --ppo-collision-penalty-s 500 --val-sweep --val-window-s 600 --val-length-weight 0.01 \
    --ppo-eval-every 5 --ppo-replay-failed-waves 0.25 --ppo-val-low-flow-weight-s 30 \
    --seed $2 --threads 1 --no-progress --out policies/replay/$3.json > policies/replay/$3.train.log 2>&1
}
(one policies/replay/s44-ma-ppo-w0.8-c200-p0.25-s50.json 56 lf-s50-w30-s56; one policies/traffic.json 58 lf-stage11-w30-s58) &
(one policies/replay/s44-ma-ppo-w0.8-c200-p0.25-s50.json 57 lf-s50-w30-s57; one policies/traffic.json 59 lf-stage11-w30-s59) &
wait
echo all done
