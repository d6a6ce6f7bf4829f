#!/bin/sh
# Low flows on four more test seeds (2-5; no run chose anything on them): VICS against the
# supervised set policy, stage 8 (policies/traffic.json) and stage 7, the baselines' settings.
set -e
B=${B:-target/release/crossway}
O=docs/set-policy/stop28/seeds
F=300,600,900,1200,1500,1800,2100,2400,2700,3000,3300
for s in 2 3 4 5; do
  $B traffic --controller vics --controller supervised:policy --policy policies/traffic.json --seed $s --flow $F --threads 2 --json $O/stage8-s$s.json > $O/stage8-s$s.txt 2>&1
  $B traffic --controller supervised:policy --policy policies/traffic-stage7.json --seed $s --flow $F --threads 2 --json $O/stage7-s$s.json > $O/stage7-s$s.txt 2>&1
done
echo done
# Stage 9 (policies/traffic.json from the second step on), bare and supervised, beside the
# overpass, up to 4800 veh/h; VICS from the stage-8 runs above (same seeds, same arrivals).
for s in 2 3 4 5; do
  $B traffic --controller supervised:policy --controller policy --controller overpass --policy policies/traffic.json --seed $s --flow $F,3600,3900,4200,4500,4800 --threads 1 --json $O/stage9-s$s.json > $O/stage9-s$s.txt 2>&1
done
# Stage 10 (policies/traffic.json from the fourth step on), the same as stage 9's lines.
for s in 2 3 4 5; do
  $B traffic --controller supervised:policy --controller policy --controller overpass --policy policies/traffic.json --seed $s --flow $F,3600,3900,4200,4500,4800 --threads 1 --json $O/stage10-s$s.json > $O/stage10-s$s.txt 2>&1
done
