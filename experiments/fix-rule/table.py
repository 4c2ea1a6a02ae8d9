#!/usr/bin/env python3
"""The table of experiments/fix-rule/run.sh: MSE (m²) of straight, heuristic and oracle at
each point, estimator and value of `estimator.fix_gate_sigma`, from each point's
references.csv.

    python3 experiments/fix-rule/table.py results/fix-rule/tune
"""
import csv
import os
import re
import sys

POLICIES = ["straight", "heuristic", "heuristic_level", "oracle"]


def main(root):
    rows = {}
    for name in sorted(os.listdir(root)):
        m = re.fullmatch(r"(.+)-(\d+)-(imm|tracker|ls)-k([\d.]+)", name)
        path = os.path.join(root, name, "references.csv")
        if not m or not os.path.exists(path):
            continue
        with open(path) as f:
            mse = {r["policy"]: float(r["mse_m2"]) for r in csv.DictReader(f)}
        rows[(m[1], int(m[2]), m[3], m[4])] = mse
    print("| path | speed (m/s) | estimator | fix_gate_sigma | " + " | ".join(POLICIES) + " |")
    print("| --- | --- | --- | --- | " + " | ".join("---" for _ in POLICIES) + " |")
    for (path, speed, method, k), mse in sorted(rows.items()):
        cells = " | ".join(f"{mse.get(p, float('nan')):.1f}" for p in POLICIES)
        print(f"| {path} | {speed} | {method} | {k} | {cells} |")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
