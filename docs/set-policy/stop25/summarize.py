"""One line per long validation (val-NAME.json + val-NAME-waves.txt in validation/):
mean delay over the eight flows bare / supervised, vehicles in a collision, deadlocks,
then the waves' success and mean length bare / supervised."""
import glob, json, os, re, sys

def summary(name, folder):
    runs = json.load(open(f"{folder}/val-{name}.json"))["runs"]
    out = [name]
    for c in ("policy", "supervised:policy"):
        rs = [r for r in runs if r["controller"] == c]
        mean = sum(r["delay_mean_s"] for r in rs) / len(rs)
        out.append(f"{c[:4]} {mean:.3f} c{sum(r['collided'] for r in rs)} dl{sum(r['deadlocks'] for r in rs)}")
    waves = open(f"{folder}/val-{name}-waves.txt").read()
    succ = re.search(r"success rate\s+(\S+)\s+(\S+)", waves).groups()
    length = re.search(r"average episode length \(steps\)\s+(\S+)\s+(\S+)", waves).groups()
    out.append(f"waves bare/sup {succ[0]} {succ[1]} len {length[0]} {length[1]}")
    return " | ".join(out)

folder = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "validation")
for f in sorted(glob.glob(f"{folder}/val-*.json")):
    print(summary(os.path.basename(f)[4:-5], folder))
