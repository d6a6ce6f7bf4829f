#!/bin/sh
# Stages 6-14 of the shipped pipeline, the lineage recorded in policies/traffic.json's
# provenance (earlier_commands from the raised-command cloning on, then its own command),
# with their recorded seeds, each stage starting from the previous stage's kept file.
# usage: sh docs/set-policy/stop33/chain-6-14.sh NAME OUTDIR START_FILE
# (from a clean worktree; B is the crossway binary). SEED_OFFSET (default 0) is added to
# every stage's seed (a replicate). Logs beside the files.
set -e
B=${B:-crossway}
N=$1; D=$2; P=$3
O=${SEED_OFFSET:-0}
T="--threads 1 --no-progress"
COMMON="--ppo-episodes 64 --ppo-lr 1e-5 --ppo-iterations 150 --wave-share 0.8 --val-sweep --val-window-s 600 --val-length-weight 0.01 --ppo-eval-every 5"
mkdir -p $D
run() { # run STEP SEED ALGO EXTRA...: one PPO stage from $P; $P becomes its output
  s=$1; seed=$(($2 + O)); algo=$3; shift 3
  out=$D/$N-$s-s$seed.json
  $B train --world traffic --algo $algo --init $P $COMMON "$@" --seed $seed $T --out $out > $D/$N-$s-s$seed.train.log 2>&1
  P=$out
}
# stage 6: cloning the file's own commands, raised (seed 26)
out=$D/$N-06-s$((26 + O)).json
$B train --world traffic --algo ppo --ppo-iterations 0 --seed $((26 + O)) --bc-init $P --bc-teacher-policy $P \
  --bc-teacher-full-above 0 --bc-loss saturating --bc-rounds 20 --bc-episodes 12 --bc-updates 300 --bc-lr 5e-5 \
  --val-sweep --val-window-s 600 $T --out $out > $D/$N-06-s$((26 + O)).train.log 2>&1
P=$out
run 07 12 ppo --ppo-collision-penalty-s 500
run 08 28 ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 500
run 09 30 ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 500
run 10 35 ma-ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 500
run 11a 41 ma-ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 500 --ppo-replay-failed-waves 0.25
run 11b 44 ma-ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 500 --ppo-replay-failed-waves 0.25
run 11c 50 ma-ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 200 --ppo-replay-failed-waves 0.25
run 11d 56 ma-ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 500 --ppo-replay-failed-waves 0.25 --ppo-val-low-flow-weight-s 30
run 11e 62 ma-ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 500 --ppo-replay-failed-waves 0.25 --ppo-val-low-flow-weight-s 60
run 12 64 ma-ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 500 --val-waves 10000 --ppo-replay-failed-waves 0.25 --ppo-val-low-flow-weight-s 60
run 13 74 ma-ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 500 --val-waves 10000 --ppo-replay-failed-waves 0.25 --ppo-val-low-flow-weight-s 200 --ppo-val-min-wave-success 0.991
run 14 85 ma-ppo --train-flow-max-vph 2400 --ppo-collision-penalty-s 500 --val-waves 10000 --ppo-replay-failed-waves 0.25 --ppo-val-low-flow-weight-s 200 --ppo-val-min-wave-success 0.991 --ppo-supervised-traffic --ppo-list-input
echo done $N $P
