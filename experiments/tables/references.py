#!/usr/bin/env python3
"""The reference table of docs/results.md: each policy's final-evaluation figures over the
seeds of several `armarl train` runs, from their `references.csv` (the run itself and the
reference policies on the same 100 final episodes).

    python3 experiments/tables/references.py RUN_DIR [RUN_DIR ...]

Prints one Markdown row per policy: the seeds' mean MSE with its Student-t 95% interval,
and the means of the median and p95 error, the deadline-miss rate and the score.
"""
import csv
import math
import sys

T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
       9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131,
       16: 2.120, 17: 2.110, 18: 2.101, 19: 2.093, 20: 2.086}


def main(dirs):
    rows = {}
    order = []
    for d in dirs:
        with open(f"{d}/references.csv") as f:
            for r in csv.DictReader(f):
                name = r["policy"].replace(" (this run)", "")
                if name not in rows:
                    rows[name] = []
                    order.append(name)
                rows[name].append({k: float(v) for k, v in r.items() if k != "policy"})
    print("| policy | seeds | MSE (m²), mean [95% CI] | median (m) | p95 (m) | misses | score |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name in order:
        rs = rows[name]
        n = len(rs)
        mean = lambda k: sum(r[k] for r in rs) / n
        m = mean("mse_m2")
        half = float("nan")
        if n > 1:
            sd = math.sqrt(sum((r["mse_m2"] - m) ** 2 for r in rs) / (n - 1))
            half = T95.get(n - 1, 1.96) * sd / math.sqrt(n)
        print(f"| {name} | {n} | {m:.1f} [{m - half:.1f}, {m + half:.1f}] | "
              f"{mean('error_median_m'):.2f} | {mean('error_p95_m'):.2f} | "
              f"{100 * mean('deadline_miss_rate'):.2f} % | {mean('score'):.2f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
