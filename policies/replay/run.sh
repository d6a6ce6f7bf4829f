#!/bin/sh
# stop 29's runs, two at a time (docs/set-policy/stop29/selection-rule.md)
B=target/release/crossway
one() {
  $B train --world traffic --algo ma-ppo --init policies/traffic.json --ppo-episodes 64 \
    --ppo-lr 1e-5 --ppo-iterations 150 --wave-share 0.8 --train-flow-max-vph 2400 \
    --ppo-collision-penalty-s 500 --val-sweep --val-window-s 600 --val-length-weight 0.01 \
    --ppo-eval-every 5 --ppo-replay-failed-waves $1 --seed $2 --threads 1 --no-progress \
    --out policies/replay/replay-p$1-s$2.json > policies/replay/replay-p$1-s$2.train.log 2>&1
}
(one 0.25 40; one 0.5 42) &
(one 0.25 41; one 0.5 43) &
wait
echo all done
