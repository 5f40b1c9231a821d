#!/usr/bin/env bash
# The source model on the held-out synthetic drives (street world along KITTI 05, 07, 10 with
# their real IMU): clean and under blur 3, fused and inertial-only poses. Writes one JSON line
# per run to training/results.jsonl, a markdown table to training/results.md, and the
# trajectory plots to docs/source/NN.svg. Usage: training/evaluate.sh [WEIGHTS]
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release/ulvio}
W=${1:-}
[ -x "$BIN" ] || cargo build --release -p ulvio-cli
mkdir -p docs/source
: > training/results.jsonl
for s in 05 07 10; do
  for sched in clean stationary:blur:3; do
    plot=(); [ "$sched" = clean ] && plot=(--plot "docs/source/$s.svg")
    "$BIN" --threads 2 run ${W:+--weights "$W"} --data ../shared/data/kitti --seq "$s" \
      --world street --schedule "$sched" --out "target/est-$s.txt" --json "${plot[@]}" \
      | tee -a training/results.jsonl
  done
done
python3 - <<'PY'
import json
rows = [json.loads(l) for l in open("training/results.jsonl")]
out = ["| seq | frames | pose | t_rel (%) | r_rel (deg/100 m) | t_rmse (m) | r_rmse (deg) | ATE se3 (m) |",
       "|---|---|---|---|---|---|---|---|"]
for r in rows:
    for k in ("fused", "inertial"):
        e = r[k]
        if e is None:
            continue
        f = lambda v, d: "-" if v is None else f"{v:.{d}f}"
        out.append(f"| {r['seq']} | {r['schedule']} | {k} | {f(e['t_rel'],2)} | {f(e['r_rel'],2)} | {f(e['t_rmse'],4)} | {f(e['r_rmse'],4)} | {f(e['ate'],2)} |")
corr = [f"{r['seq']} {r['schedule']}: {r['corr_t_err']}" for r in rows]
out += ["", "Correlation of the per-pair translation errors, fused and inertial: " + "; ".join(corr)]
open("training/results.md", "w").write("\n".join(out) + "\n")
print("\n".join(out))
PY
