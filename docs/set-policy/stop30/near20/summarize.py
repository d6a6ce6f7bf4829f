"""Near capacity over twenty hour-long validation seeds: per file and flow the pooled, median
and largest supervised delay, and per seed the ratio to stage 12 on the same arrivals.
usage: python3 docs/set-policy/stop30/near20/summarize.py"""
import json
import statistics as st

D = "docs/set-policy/stop30/near20"
SEEDS = range(1000020, 1000040)
NAMES = ["stage12", "hf1-w5-s70", "hf1-w20-s71", "hf2-h0.15-s72"]

runs = {}
for n in NAMES:
    per = {}
    for s in SEEDS:
        for r in json.load(open(f"{D}/{n}-s{s}.json"))["runs"]:
            per.setdefault(r["flow_vph"], []).append(r)
    runs[n] = per

for n, per in runs.items():
    cells = []
    for q in sorted(per):
        x = per[q]
        pooled = sum(r["delay_mean_s"] * r["served"] for r in x) / sum(r["served"] for r in x)
        bad = sum(r["collisions"] + r["unserved"] for r in x)
        cells.append(
            f"{q:.0f}: pooled {pooled:.2f} s, median {st.median(r['delay_mean_s'] for r in x):.2f},"
            f" max {max(r['delay_mean_s'] for r in x):.1f}, collided or unserved {bad}"
        )
    print(f"{n:15s}", " | ".join(cells))
for n in NAMES[1:]:
    cells = []
    for q in sorted(runs[n]):
        ratios = [a["delay_mean_s"] / b["delay_mean_s"] for a, b in zip(runs[n][q], runs["stage12"][q])]
        cells.append(
            f"{q:.0f}: median ratio {st.median(ratios):.3f}, lower on {sum(r < 1 for r in ratios)}/20"
        )
    print(f"{n:15s} vs stage 12:", " | ".join(cells))
