#!/bin/sh
# Twenty more hour-long validation seeds near capacity (1,000,020-1,000,039), supervised,
# for stage 12 and the stop's three trained files: is a near-capacity gain real or a seed's?
# usage: sh docs/set-policy/stop30/near20/run.sh   (from the repository root; PATH holds crossway)
# The JSON here had each run's per-scene-size compute table removed (timings, not figures).
set -e
D=docs/set-policy/stop30/near20
for n in stage12 hf1-w5-s70 hf1-w20-s71 hf2-h0.15-s72; do
  F=policies/nearcap/$n.json; [ $n = stage12 ] && F=policies/traffic.json
  for s in $(seq 1000020 1000039); do
    crossway traffic --controller supervised:policy --policy $F --seed $s --warmup-s 120 --window-s 3600 --flow 5100,5400,5700 --threads 2 --json $D/$n-s$s.json > /dev/null 2>&1
  done
done
