"""Supervised (and bare) set policy against the baselines, flow by flow, on one seed.

usage: python3 against-baselines.py BASELINES.json POLICY_SWEEP.json [OVERPASS_LIMIT]
Prints, per flow up to the best baseline's capacity, the supervised policy's mean delay over
the best of fcfs / vics / signal / stop (among those that served every vehicle without a
collision) and over the overpass, and the bare collisions.
"""
import json
import sys

base = json.load(open(sys.argv[1]))
pol = json.load(open(sys.argv[2]))


def table(d):
    t = {}
    for r in d["runs"]:
        t.setdefault(r["flow_vph"], {})[r["controller"]] = r
    return t


b, p = table(base), table(pol)
caps = base["capacity_vph"]
best_cap = max(caps.get(c, 0) or 0 for c in ("fcfs", "vics", "signal", "stop"))
met, total, arrivals, collided = 0, 0, 0, 0
for q in sorted(p):
    if q > best_cap or q not in b:
        continue
    sup = p[q]["supervised:policy"]
    bare = p[q].get("policy")
    cands = {c: b[q][c]["delay_mean_s"] for c in ("fcfs", "vics", "signal", "stop") if c in b[q] and b[q][c]["unserved"] == 0 and b[q][c]["collisions"] == 0}
    best = min(cands, key=cands.get)
    ratio = sup["delay_mean_s"] / cands[best]
    over = sup["delay_mean_s"] / b[q]["overpass"]["delay_mean_s"]
    total += 1
    met += ratio <= 1.0
    line = f"{int(q):5d}  sup {sup['delay_mean_s']:.4f} s  best {best} {cands[best]:.4f}  ratio {ratio:.3f}{' *' if ratio <= 1 else '  '}  overpass x{over:.2f}  sup coll {sup['collisions']}"
    if bare is not None:
        line += f"  bare collided {bare['collided']}/{bare['arrivals']}"
        if q <= 4800:
            arrivals += bare["arrivals"]
            collided += bare["collided"]
    print(line)
print(f"at or below the best baseline at {met} of {total} flows up to {int(best_cap)} veh/h")
print(f"capacity: supervised {pol['capacity_vph'].get('supervised:policy')}, best baseline {best_cap}")
if arrivals:
    print(f"bare collided up to 4800 veh/h: {collided} of {arrivals} ({1e4 * collided / arrivals:.0f} per 10,000)")
