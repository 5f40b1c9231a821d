#!/bin/sh
# The tuning runs (training drives only): 06 with proxies from 09, 09 with proxies from 06.
cd /work/wt-exp
B=target/release/ulvio
nice -n 10 $B experiment tune --data /work/shared/data/kitti --seq 06 --calib 09 --frames 500 --out results/tuning/06
nice -n 10 $B experiment tune --data /work/shared/data/kitti --seq 09 --calib 06 --frames 500 --out results/tuning/09

# Session 10 (the teacher with source-row distances and learnt sigma; defaults chosen from these):
for s in 06:09 09:06; do q=${s%:*}; c=${s#*:}
  $B experiment tune --data /work/shared/data/kitti --seq $q --calib $c --frames 500 --clean-secs 10 --kinds blur,rain,snow,contrast --betas 1,0.3,0.1 --sgd-lrs 3e-4,1e-3,3e-3 --adam-lrs --matching euclidean --out results/tuning/speed-source-$q
  $B experiment tune --data /work/shared/data/kitti --seq $q --calib $c --frames 500 --clean-secs 10 --kinds blur,rain,snow,contrast --betas 1 --sgd-lrs 1e-3 --adam-lrs --fixed-sigma --matching euclidean --out results/tuning/speed-source-fixed-sigma-$q
  $B experiment tune --data /work/shared/data/kitti --seq $q --calib $c --frames 500 --clean-secs 10 --kinds blur,rain,snow,contrast --betas 1 --sgd-lrs 1e-3 --adam-lrs --source-every 0 --matching euclidean --out results/tuning/speed-adapted-distances-$q
done
