"""Rule 1' of stop 28's fourth step: per file, the mean over the flows of the pooled ratio
(total delay over total served, over the four validation seeds) supervised / VICS."""
import json

O = "docs/set-policy/stop28/validation4"
SEEDS = [1000001, 1000002, 1000003, 1000004]
NAMES = ["stage9", "stage10", "ma-ppo-w0.8-s34", "ma-ppo-w0.8-s35", "ppo-w0.95-s36", "ma-ppo-w0.95-s37"]


def runs(path):
    return {(r["flow_vph"], r["controller"]): r for r in json.load(open(path))["runs"]}


vics = [runs(f"{O}/stage9-s{s}.json") for s in SEEDS]
flows = sorted(q for (q, c) in vics[0] if c == "vics")
for name in NAMES:
    sup = [runs(f"{O}/{name}-s{s}.json") for s in SEEDS]
    ratios = []
    for q in flows:
        tp = sum(d[(q, "supervised:policy")]["delay_mean_s"] * d[(q, "supervised:policy")]["served"] for d in sup)
        tv = sum(d[(q, "vics")]["delay_mean_s"] * d[(q, "vics")]["served"] for d in vics)
        assert all(d[(q, "supervised:policy")]["collisions"] == 0 for d in sup)
        ratios.append(tp / tv)
    cells = " ".join(f"{r:.3f}" for r in ratios)
    print(f"{name:18s} mean {sum(ratios) / len(ratios):.4f} | {cells}")
