"""Test seeds 2-5 (no run chose anything on them): set-policy files against VICS at the low
flows, and beside the overpass and bare up to 4800 veh/h, with stage 10's figures (stop 28's
runs, same seeds and arrivals) beside.

usage: python3 docs/set-policy/stop29/seeds/summarize.py [NAME=DIR ...]   (from the repository root)
Each NAME=DIR reads DIR/NAME-s2.json to DIR/NAME-s5.json; with none, stop 29's stages 12 and
11 (docs/set-policy/stop29/seeds). Stage 13 beside stage 12 (stop 30):
  python3 docs/set-policy/stop29/seeds/summarize.py stage13=docs/set-policy/stop30/seeds stage12=docs/set-policy/stop29/seeds
Ratios are of mean delays pooled over the seeds (total delay over total served)."""
import json
import sys

SEEDS = [2, 3, 4, 5]
OLD = "docs/set-policy/stop28/seeds"


def runs(path):
    return {(r["flow_vph"], r["controller"]): r for r in json.load(open(path))["runs"]}


def pooled(rs):
    return sum(r["delay_mean_s"] * r["served"] for r in rs)


vics = [runs(f"{OLD}/stage8-s{s}.json") for s in SEEDS]
HERE = "docs/set-policy/stop29/seeds"
chosen = [a.split("=", 1) for a in sys.argv[1:]] or [("stage12", HERE), ("stage11", HERE)]
files = {name: [runs(f"{folder}/{name}-s{s}.json") for s in SEEDS] for name, folder in chosen}
files["stage10"] = [runs(f"{OLD}/stage10-s{s}.json") for s in SEEDS]
low = sorted({q for (q, c) in vics[0] if c == "vics"})
print("flow  | " + " | ".join(f"{n} / vics, seeds <= vics" for n in files))
for q in low:
    tv = pooled([d[(q, "vics")] for d in vics])
    cells = []
    for name, data in files.items():
        sup = [d[(q, "supervised:policy")] for d in data]
        assert sum(x["collisions"] for x in sup) == 0
        wins = sum(x["delay_mean_s"] <= d[(q, "vics")]["delay_mean_s"] for x, d in zip(sup, vics))
        cells.append(f"{pooled(sup) / tv:.3f} {wins}/{len(SEEDS)}")
    print(f"{int(q):5d} | " + " | ".join(cells))
for name, data in files.items():
    print()
    print(f"{name}, flow: supervised / overpass (pooled), bare collided / arrivals")
    arr = col = 0
    for q in sorted({q for (q, c) in data[0]}):
        sup = [d[(q, "supervised:policy")] for d in data]
        ovp = [d[(q, "overpass")] for d in data]
        bare = [d[(q, "policy")] for d in data]
        a, c = sum(r["arrivals"] for r in bare), sum(r["collided"] for r in bare)
        arr, col = arr + a, col + c
        print(f"{int(q):5d}  x{pooled(sup) / pooled(ovp):.2f}  {c}/{a}")
    print(f"bare collided up to 4800 veh/h over the four seeds: {col} of {arr} ({1e4 * col / arr:.0f} per 10,000)")
