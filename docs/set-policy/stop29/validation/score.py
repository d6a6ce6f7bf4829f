"""Stop 29's rules 3 and 4 per file: the guard (supervised delay at 5100-6000 veh/h against
twice the stage-5 file's) and the mean over 300-3300 veh/h of the pooled supervised / VICS
ratio over validation seeds 1,000,001-1,000,004 (VICS from stop 28's runs), with the bare
collided vehicles of those runs beside.
usage: python3 docs/set-policy/stop29/validation/score.py NAME...  (from the repository root)"""
import json, sys

SEEDS = [1000001, 1000002, 1000003, 1000004]
GUARD = {5100: 3.72, 5400: 4.98, 5700: 10.0, 6000: 21.4}


def runs(path):
    return {(r["flow_vph"], r["controller"]): r for r in json.load(open(path))["runs"]}


vics = [runs(f"docs/set-policy/stop28/validation4/stage9-s{s}.json") for s in SEEDS]
flows = sorted(q for (q, c) in vics[0] if c == "vics")
for name in sys.argv[1:]:
    cap = runs(f"docs/set-policy/stop29/validation/cap-{name}.json")
    guard = [cap[(float(q), "supervised:policy")]["delay_mean_s"] for q in GUARD]
    ok = all(g <= lim for g, lim in zip(guard, GUARD.values()))
    sup = [runs(f"docs/set-policy/stop29/validation4/{name}-s{s}.json") for s in SEEDS]
    ratios = []
    for q in flows:
        tp = sum(d[(q, "supervised:policy")]["delay_mean_s"] * d[(q, "supervised:policy")]["served"] for d in sup)
        tv = sum(d[(q, "vics")]["delay_mean_s"] * d[(q, "vics")]["served"] for d in vics)
        assert all(d[(q, "supervised:policy")]["collisions"] == 0 for d in sup)
        ratios.append(tp / tv)
    bare = sum(d[(q, "policy")]["collisions"] for d in sup for q in flows if (q, "policy") in d)
    cells = " ".join(f"{r:.3f}" for r in ratios)
    gs = " / ".join(f"{g:.2f}" for g in guard)
    print(f"{name:18s} guard {gs} {'pass' if ok else 'FAIL'} | rule 4 mean {sum(ratios) / len(ratios):.5f} | {cells} | bare collided {bare}")
