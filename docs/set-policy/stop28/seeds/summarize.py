"""Test seeds 2-5 (no run chose anything on them): the supervised set policy against VICS at
the low flows, and stages 10 and 9 beside the overpass and bare up to 4800 veh/h.

usage: python3 summarize.py   (from the repository root)
Ratios are of mean delays pooled over the seeds (total delay over total served); "seeds <=
vics" counts the seeds at which the policy's mean delay is at most VICS's; the excess is in
vehicle-steps per hour of traffic (one vehicle one step later is 1).
"""
import json

D = "docs/set-policy/stop28/seeds"
SEEDS = [2, 3, 4, 5]
FILES = [("stage10", "stage10"), ("stage9", "stage9"), ("stage8", "stage8"), ("stage7", "stage7")]


def runs(path):
    return {(r["flow_vph"], r["controller"]): r for r in json.load(open(path))["runs"]}


data = {name: [runs(f"{D}/{prefix}-s{s}.json") for s in SEEDS] for name, prefix in FILES}


def pooled(rs):
    return sum(r["delay_mean_s"] * r["served"] for r in rs), sum(r["served"] for r in rs)


flows = sorted({q for (q, c) in data["stage8"][0] if c == "vics"})
print("flow  | " + " | ".join(f"{n} / vics, seeds <= vics" for n, _ in FILES) + " | stage 10 excess veh-steps/h")
for q in flows:
    vics = [d[(q, "vics")] for d in data["stage8"]]
    tv, _ = pooled(vics)
    cells = []
    for name, _ in FILES:
        sup = [d[(q, "supervised:policy")] for d in data[name]]
        tp, _ = pooled(sup)
        wins = sum(x["delay_mean_s"] <= y["delay_mean_s"] for x, y in zip(sup, vics))
        assert sum(x["collisions"] for x in sup) == 0
        cells.append(f"{tp / tv:.3f} {wins}/{len(SEEDS)}")
        if name == "stage10":
            excess = (tp - tv) / 0.1 / len(SEEDS)
    print(f"{int(q):5d} | " + " | ".join(cells) + f" | {excess:+.0f}")
for name in ("stage10", "stage9"):
    print()
    print(f"{name}, flow: supervised / overpass (pooled), bare collided / arrivals")
    arr = col = 0
    for q in sorted({q for (q, c) in data[name][0]}):
        sup = [d[(q, "supervised:policy")] for d in data[name]]
        ovp = [d[(q, "overpass")] for d in data[name]]
        bare = [d[(q, "policy")] for d in data[name]]
        a, c = sum(r["arrivals"] for r in bare), sum(r["collided"] for r in bare)
        arr, col = arr + a, col + c
        print(f"{int(q):5d}  x{pooled(sup)[0] / pooled(ovp)[0]:.2f}  {c}/{a}")
    print(f"bare collided up to 4800 veh/h over the four seeds: {col} of {arr} ({1e4 * col / arr:.0f} per 10,000)")
