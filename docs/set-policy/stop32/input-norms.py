"""Readout 1 of stop 32: the norm of each encoder input's first-layer weights (over the
encoder's hidden units) of a set-policy file; prints the list input's (the last pair
input) beside the median of the other pair inputs'. In a file without the list input the
last column's weights are those it was initialised with (its input is always 0).
usage: python3 docs/set-policy/stop32/input-norms.py FILE..."""
import json
import math
import statistics
import sys

OWN_DIM = 10
for path in sys.argv[1:]:
    policy = json.load(open(path))["policy"]
    layer = policy["net"]["encoder"]["layers"][0]
    rows, cols, w = layer["rows"], layer["cols"], layer["weights"]  # row-major out x in
    norms = [math.sqrt(sum(w[i * cols + j] ** 2 for i in range(rows))) for j in range(cols)]
    pairs = norms[OWN_DIM:]
    if len(pairs) < 16:
        print(f"{path}: made before the list input ({len(pairs)} pair inputs)")
        continue
    others = statistics.median(pairs[:-1])
    print(f"{path}: list_input {policy.get('list_input', False)}, list column norm "
          f"{pairs[-1]:.3f}, other pair inputs' median {others:.3f} "
          f"(ratio {pairs[-1] / others:.3f}), own inputs' median {statistics.median(norms[:OWN_DIM]):.3f}")
