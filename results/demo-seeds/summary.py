"""Each drive's change of TTA against the source on the corrupted frames (t_rmse), from
`runs.txt`, with the mean, the median, the drives better and the worst drive per variant.
Usage: python3 results/demo-seeds/summary.py results/demo-seeds/runs.txt"""
import re
import statistics
import sys

runs: dict[str, dict[int, float]] = {}
for line in open(sys.argv[1]):
    m = re.match(r"seed (\d+) ([\w-]+) \|.*t_rmse ([+-][\d.]+) %", line)
    if m:
        runs.setdefault(m.group(2), {})[int(m.group(1))] = float(m.group(3))
for variant, by_seed in runs.items():
    ch = list(by_seed.values())
    worst = max(by_seed, key=lambda s: by_seed[s])
    print(
        f"{variant}: {len(ch)} drives, mean {statistics.mean(ch):+.1f} %, median "
        f"{statistics.median(ch):+.1f} %, better on {sum(c < 0 for c in ch)}, worst drive "
        f"{worst} at {by_seed[worst]:+.1f} %, best {min(ch):+.1f} %"
    )
