#!/bin/sh
# stop 29's sixth step, two at a time (docs/set-policy/stop29/selection-rule.md)
B=target/release/crossway
one() {
  $B train --world traffic --algo ma-ppo --init $1 --ppo-episodes 64 --ppo-lr 1e-5 \
    --ppo-iterations 150 --wave-share 0.8 --train-flow-max-vph 2400 \
    --ppo-collision-penalty-s 500 --val-sweep --val-window-s 600 --val-length-weight 0.01 \
    --ppo-eval-every 5 --ppo-replay-failed-waves $2 --ppo-val-low-flow-weight-s $3 \
    --seed $4 --threads 1 --no-progress --out policies/replay/$5.json > policies/replay/$5.train.log 2>&1
}
S59=policies/replay/lf-stage11-w30-s59.json
S56=policies/replay/lf-s50-w30-s56.json
(one $S59 0.5 30 60 lf6-s59-p0.5-w30-s60; one $S59 0.25 30 63 lf6-s59-p0.25-w30-s63) &
(one $S59 0.5 30 61 lf6-s59-p0.5-w30-s61; one $S56 0.25 60 62 lf6-s56-p0.25-w60-s62) &
wait
echo all done
