"""Count the flows where supervised:policy's mean delay is at most vics's (stop 28 rule 1)."""
import json, sys
for path in sys.argv[1:]:
    runs = json.load(open(path))["runs"]
    by = {}
    for r in runs:
        by.setdefault(r["flow_vph"], {})[r["controller"]] = r
    won, cells = 0, []
    for q in sorted(by):
        p, v = by[q]["supervised:policy"], by[q]["vics"]
        ratio = p["delay_mean_s"] / v["delay_mean_s"]
        won += ratio <= 1.0
        cells.append(f"{int(q)} {ratio:.3f}{'' if p['collisions'] == 0 else ' COLL'}")
    print(f"{path}: {won}/{len(by)} at or below vics | " + ", ".join(cells))
