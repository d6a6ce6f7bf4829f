#!/bin/sh
# Stages 1-5 of the shipped pipeline (docs/set-policy.md: cloning supervised VICS, 20 PPO
# iterations, cloning with nine waves in ten episodes, 450 PPO iterations validated on the
# sweep, 250 more at a five times larger collision penalty), with their recorded seeds, from
# a random network. usage: sh docs/set-policy/stop32/chain-1-5.sh NAME OUTDIR [--bc-list-input]
# (from a clean worktree; B is the crossway binary). With --bc-list-input the network reads
# the supervisor's priority list from stage 1 on (the later stages keep it from their
# initial file). Each stage starts from the previous stage's kept file; logs beside them.
# SEED_OFFSET (default 0) is added to every stage's seed (a replicate of the chain).
set -e
B=${B:-crossway}
N=$1; D=$2; L=$3
O=${SEED_OFFSET:-0}
T="--threads 1 --no-progress"
mkdir -p $D
$B train --world traffic --algo ma-ppo --ppo-iterations 0 --seed $((3 + O)) --bc-teacher vics --bc-vics-iterations 100 \
  --bc-rounds 100 --bc-episodes 8 --bc-updates 3000 --train-flow-max-vph 4200 $L $T \
  --out $D/vbc-$N-s3.json > $D/vbc-$N-s3.train.log 2>&1
$B train --world traffic --algo ppo --init $D/vbc-$N-s3.json --seed $((2 + O)) $T --out $D/ppo-$N-s2.json > $D/ppo-$N-s2.train.log 2>&1
$B train --world traffic --algo ppo --ppo-iterations 0 --seed $((6 + O)) --bc-init $D/ppo-$N-s2.json --bc-teacher vics \
  --bc-vics-iterations 100 --wave-share 0.9 --bc-rounds 30 --bc-episodes 24 --bc-updates 1000 --bc-lr 1e-4 \
  --train-flow-max-vph 4200 --val-length-weight 0.1 $L $T --out $D/wbc-$N-s6.json > $D/wbc-$N-s6.train.log 2>&1
$B train --world traffic --algo ppo --init $D/wbc-$N-s6.json --ppo-episodes 64 --ppo-lr 1e-5 --ppo-iterations 450 \
  --wave-share 0.5 --val-sweep --val-window-s 600 --val-length-weight 0.01 --ppo-eval-every 5 --seed $((1 + O)) $T \
  --out $D/big-$N-s1.json > $D/big-$N-s1.train.log 2>&1
$B train --world traffic --algo ppo --init $D/big-$N-s1.json --ppo-episodes 64 --ppo-lr 1e-5 --ppo-iterations 250 \
  --wave-share 0.8 --ppo-collision-penalty-s 500 --val-sweep --val-window-s 600 --val-length-weight 0.01 \
  --ppo-eval-every 5 --seed $((11 + O)) $T --out $D/ft-$N-s11.json > $D/ft-$N-s11.train.log 2>&1
echo done $N
