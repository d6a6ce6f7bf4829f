"""Stop 32's second-seed readout (2): near capacity, the supervised delay of each arm pooled
over its chains' files and validation seeds 1,000,013-1,000,016 (weighted by vehicles
served), per flow, and arm L over arm N.
usage: python3 docs/set-policy/stop32/pool-near.py   (from the repository root)"""
import json

V = "docs/set-policy/stop30/validation"
SEEDS = [1000013, 1000014, 1000015, 1000016]
ARMS = {"L": ["c32L", "c32L2"], "N": ["c32N", "c32N2"]}


def pooled(names):
    total, served = {}, {}
    for name in names:
        for s in SEEDS:
            for r in json.load(open(f"{V}/near-{name}-s{s}.json"))["runs"]:
                if r["controller"] != "supervised:policy":
                    continue
                q = r["flow_vph"]
                total[q] = total.get(q, 0.0) + r["delay_mean_s"] * r["served"]
                served[q] = served.get(q, 0) + r["served"]
    return {q: total[q] / served[q] for q in sorted(total)}


arm = {a: pooled(n) for a, n in ARMS.items()}
ratios = {q: arm["L"][q] / arm["N"][q] for q in arm["L"]}
for a in ARMS:
    print(a, " ".join(f"{q:.0f}: {d:.2f} s" for q, d in arm[a].items()))
print("L / N", " ".join(f"{q:.0f}: {r:.3f}" for q, r in ratios.items()),
      f"| mean {sum(ratios.values()) / len(ratios):.3f}")
