#!/bin/sh
# The tuning runs (training drives only): 06 with proxies from 09, 09 with proxies from 06.
# Run from anywhere; writes into results/tuning/. B=path/to/ulvio to use another binary.
cd "$(dirname "$0")/../.."
B=${B:-target/release/ulvio}
# These folders record the binary of their day: 06 and 09 the decoder teacher's grids on the
# weights before the weight-averaged continuation (today: add --teacher decoder, and --weights
# with those weights); the maps-* runs predate the learnt distance scale (today: add
# --fixed-scale to the raw and the mapped runs alike).
nice -n 10 $B experiment tune --data ../shared/data/kitti --seq 06 --calib 09 --frames 500 --out results/tuning/06
nice -n 10 $B experiment tune --data ../shared/data/kitti --seq 09 --calib 06 --frames 500 --out results/tuning/09

# The speed teacher with source-row distances and learnt sigma (the defaults lr 1e-3, beta 1
# were chosen from these; Euclidean matching, as when they were made):
for s in 06:09 09:06; do q=${s%:*}; c=${s#*:}
  $B experiment tune --data ../shared/data/kitti --seq $q --calib $c --frames 500 --clean-secs 10 --kinds blur,rain,snow,contrast --betas 1,0.3,0.1 --sgd-lrs 3e-4,1e-3,3e-3 --adam-lrs --matching euclidean --out results/tuning/speed-source-$q
  $B experiment tune --data ../shared/data/kitti --seq $q --calib $c --frames 500 --clean-secs 10 --kinds blur,rain,snow,contrast --betas 1 --sgd-lrs 1e-3 --adam-lrs --fixed-sigma --matching euclidean --out results/tuning/speed-source-fixed-sigma-$q
  $B experiment tune --data ../shared/data/kitti --seq $q --calib $c --frames 500 --clean-secs 10 --kinds blur,rain,snow,contrast --betas 1 --sgd-lrs 1e-3 --adam-lrs --source-every 0 --matching euclidean --out results/tuning/speed-adapted-distances-$q
done

# Distance maps fitted on the calibration drive (`--map-distances`; kept off by these):
# continual on the training drives 06 and 09 (proxies and maps from the other), and on the
# first 1,500 frames of 00, 02, 08 (proxies and maps from 06, as the test experiments).
for s in 06:09 09:06 00:06 02:06 08:06; do q=${s%:*}; c=${s#*:}
  f=""; case $q in 00|02|08) f="--frames 1500";; esac
  for m in raw mapped; do
    flag=""; [ $m = mapped ] && flag="--map-distances"
    echo "$B --threads 1 experiment continual --data ../shared/data/kitti --seqs $q --calib $c $f --methods source,tta $flag --out results/tuning/maps-$q-$m"
  done
done | xargs -P 2 -I{} sh -c "{} > /dev/null"

# The distance scale learnt online (`--learn-scale PRIOR_SD,WALK`; chosen from these): continual on
# 06/09 (proxies from each other) with two settings, then 0.1,0.002 on 00/02/08 (proxies from 06).
for s in 06:09 09:06; do q=${s%:*}; c=${s#*:}
  for ls in 0.2,0.01 0.1,0.002; do
    echo "$B --threads 1 experiment continual --data ../shared/data/kitti --seqs $q --calib $c --methods source,tta --learn-scale $ls --out results/tuning/learn-scale-${ls%,*}-$q"
  done
done | xargs -P 2 -I{} sh -c "{} > /dev/null"
for q in 00 02 08; do
  echo "$B --threads 1 experiment continual --data ../shared/data/kitti --seqs $q --calib 06 --frames 1500 --methods source,tta --learn-scale 0.1,0.002 --out results/tuning/learn-scale-0.1-$q"
done | xargs -P 2 -I{} sh -c "{} > /dev/null"
