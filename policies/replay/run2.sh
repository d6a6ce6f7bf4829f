#!/bin/sh
# stop 29's second step, two at a time (docs/set-policy/stop29/selection-rule.md)
B=target/release/crossway
one() {
  $B train --world traffic --algo ma-ppo --init $1 --ppo-episodes 64 --ppo-lr 1e-5 \
    --ppo-iterations 150 --wave-share 0.8 --train-flow-max-vph 2400 \
    --ppo-collision-penalty-s 500 --val-sweep --val-window-s 600 --val-length-weight 0.01 \
    --ppo-eval-every 5 --ppo-replay-failed-waves $2 --seed $3 --threads 1 --no-progress \
    --out policies/replay/$4.json > policies/replay/$4.train.log 2>&1
}
(one policies/traffic.json 0.1 46 replay-p0.1-s46; one policies/replay/replay-p0.25-s41.json 0.25 44 s41-p0.25-s44) &
(one policies/traffic.json 0.25 47 replay-p0.25-s47; one policies/replay/replay-p0.25-s41.json 0.25 45 s41-p0.25-s45) &
wait
echo all done
