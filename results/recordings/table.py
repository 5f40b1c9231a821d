#!/usr/bin/env python3
"""The acceptance table (markdown) from runs.jsonl: one `ulvio run --json` line per run.

Usage: python3 results/recordings/table.py results/recordings/runs.jsonl > results/recordings/acceptance.md
"""
import json
import sys


def f(v, digits=2):
    return "-" if v is None else f"{v:.{digits}f}"


rows = [json.loads(line) for line in open(sys.argv[1]) if line.strip()]
print("| run | t_rel (%) | r_rel (deg/100 m) | t_rmse (m) | r_rmse (deg) | ATE (m) | "
      "inertial-only t_rel (%) | inertial-only ATE (m) | pairs |")
print("|---|---|---|---|---|---|---|---|---|")
for r in rows:
    run = r["run"]
    e, i = run["fused"], run["inertial"] or {}
    pairs = run.get("pairs")
    if pairs is None:
        a, b = run["frames"]
        pairs = b - a - 1
    print(f"| {r['name']} | {f(e['t_rel'])} | {f(e['r_rel'])} | {f(e['t_rmse'], 4)} | "
          f"{f(e['r_rmse'], 4)} | {f(e['ate'])} | {f(i.get('t_rel'))} | {f(i.get('ate'))} | "
          f"{pairs} |")
