"""Rule 6 of stop 30: per flow, the supervised delay pooled over validation seeds
1,000,013-1,000,016, over stage 12's and over the overpass's; their mean over the flows.
usage: python3 docs/set-policy/stop30/validation/score-near.py [--ref REF] NAME...
(the reference is stage12 unless --ref names another file's runs, e.g. stage13 in stop 31)"""
import json
import sys

V = "docs/set-policy/stop30/validation"
SEEDS = [1000013, 1000014, 1000015, 1000016]


def pooled(name, controller):
    total, served, collisions = {}, {}, 0
    for s in SEEDS:
        for r in json.load(open(f"{V}/near-{name}-s{s}.json"))["runs"]:
            if r["controller"] != controller:
                continue
            q = r["flow_vph"]
            total[q] = total.get(q, 0.0) + r["delay_mean_s"] * r["served"]
            served[q] = served.get(q, 0) + r["served"]
            collisions += r["collisions"] + r.get("unserved", 0)
    return {q: total[q] / served[q] for q in sorted(total)}, collisions


args = sys.argv[1:]
REF = "stage12"
if args[:1] == ["--ref"]:
    REF, args = args[1], args[2:]
ref, _ = pooled(REF, "supervised:policy")
over, _ = pooled(REF, "overpass")
for name in [REF] + [n for n in args if n != REF]:
    d, bad = pooled(name, "supervised:policy")
    to_ref = [d[q] / ref[q] for q in ref]
    to_over = [d[q] / over[q] for q in over]
    cells = " ".join(f"{q:.0f}: {d[q]:.2f} s ({d[q] / over[q]:.2f}x overpass)" for q in d)
    print(f"{name:28s} rule 6 {sum(to_ref) / len(to_ref):.4f} | {cells} | collided or unserved {bad}")
