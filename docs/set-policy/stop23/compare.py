"""MA-PPO against PPO from the same start: per run, the best mean supervised validation
delay over the eight flows within the first N iterations, and the first iteration (and real
vehicle-steps) at or below a threshold.

usage: python3 compare.py THRESHOLD_S MAX_ITERATIONS LOG.jsonl...
"""
import json
import sys

thr, cap = float(sys.argv[1]), int(sys.argv[2])
for path in sys.argv[3:]:
    rows = []
    wall = {}
    for line in open(path):
        d = json.loads(line)
        wall[d["iteration"]] = d.get("wall_s", 0.0)
        v = d.get("validation")
        if not v or d["iteration"] > cap:
            continue
        sweep = v["supervised_sweep"]
        delay = sum(min(f["delay_mean_s"], 1e3) for f in sweep) / len(sweep)
        rows.append((d["iteration"], d.get("real_samples", 0), d.get("virtual_samples", 0), delay))
    best = min(rows, key=lambda r: r[3])
    first = next((r for r in rows if r[3] <= thr), None)
    last = rows[-1]
    virt = last[2] / last[1] if last[1] else 0.0
    per_it = wall.get(last[0], 0.0) / max(last[0], 1)
    reach = f"{first[0]} ({first[1] / 1e6:.1f} M)" if first else f"not within {cap}"
    print(f"{path.split('/')[-1]}: best {best[3]:.3f} (it {best[0]}); first <= {thr:.2f}: {reach}; virtual/real {virt:.1f}; wall/it {per_it:.1f} s")
