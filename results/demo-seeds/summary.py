"""Each drive's change of TTA against the source on the corrupted frames (t_rmse), from
`runs.txt`, with the mean, the median, the drives better and the worst drive per variant;
with `--table`, also the per-drive Markdown table of the README (the first two variants).
Usage: python3 results/demo-seeds/summary.py results/demo-seeds/runs.txt [--table]"""
import re
import statistics
import sys

runs: dict[str, dict[int, float]] = {}
rows: dict[str, dict[int, tuple[str, str, str]]] = {}
for line in open(sys.argv[1]):
    m = re.match(r"seed (\d+) ([\w-]+) \|.*t_rmse ([+-][\d.]+) %( \(blur ([+-][\d.]+) %, rain ([+-][\d.]+) %\))?", line)
    if m:
        seed, variant = int(m.group(1)), m.group(2)
        runs.setdefault(variant, {})[seed] = float(m.group(3))
        src = re.search(r"corrupted-source\s+([\d.]+)", line)
        tta = re.search(r"corrupted-tta\s+([\d.]+)", line)
        parts = f" ({m.group(5)}, {m.group(6)})" if m.group(4) else ""
        rows.setdefault(variant, {})[seed] = (
            src.group(1) if src else "-",
            tta.group(1) if tta else "-",
            f"{m.group(3)} %{parts}",
        )
for variant, by_seed in runs.items():
    ch = list(by_seed.values())
    worst = max(by_seed, key=lambda s: by_seed[s])
    print(
        f"{variant}: {len(ch)} drives, mean {statistics.mean(ch):+.1f} %, median "
        f"{statistics.median(ch):+.1f} %, better on {sum(c < 0 for c in ch)}, worst drive "
        f"{worst} at {by_seed[worst]:+.1f} %, best {min(ch):+.1f} %"
    )
if "--table" in sys.argv[2:]:
    names = list(rows)[:2]
    head = " | ".join(f"{n}: TTA (m) | change (blur, rain)" for n in names)
    print(f"\n| drive | source, corrupted (m) | {head} |")
    print("|---|---|" + "---|---|" * len(names))
    for seed in sorted(rows[names[0]]):
        cells = " | ".join(
            f"{rows[n][seed][1]} | {rows[n][seed][2]}" if seed in rows[n] else "- | -" for n in names
        )
        print(f"| {seed} | {rows[names[0]][seed][0]} | {cells} |")
