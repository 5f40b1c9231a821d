#!/bin/sh
# The tuning runs (training drives only): 06 with proxies from 09, 09 with proxies from 06.
cd /work/wt-exp
B=target/release/ulvio
nice -n 10 $B experiment tune --data /work/shared/data/kitti --seq 06 --calib 09 --frames 500 --out results/tuning/06
nice -n 10 $B experiment tune --data /work/shared/data/kitti --seq 09 --calib 06 --frames 500 --out results/tuning/09
