#!/usr/bin/env python3
"""The goal table of issue #9 in docs/results.md: a learner's final evaluation over seeds,
beside the same learner with its movement frozen (`learning.movement = "straight"`) and the
reference policies on the same 100 final episodes, with the paired differences the goal is
judged by.

    python3 experiments/tables/goal.py LEARNED_DIR... -- FROZEN_DIR...

The two lists are paired by seed (each run's `config.toml` names it). Prints the table (MSE
mean with its Student-t 95% interval, the seeds' mean median, p95, miss rate and score with
its interval), each paired difference of the MSE (learned − other) with its interval, and
the learner's seeds one by one with the geometry of their final evaluation
(`final_eval.csv`: the active UAV's and the passive UAVs' mean distance to the target and
the geometry's predicted MSE), which shows what sets one seed apart from another.
"""
import csv
import math
import re
import sys

from references import T95  # the Student-t table of the reference table's script


def seed_of(d):
    with open(f"{d}/config.toml") as f:
        text = f.read()
    m = re.search(r"\[seeds\]\s*\nseed = (\d+)", text)
    if not m:
        sys.exit(f"{d}/config.toml names no [seeds] seed")
    return int(m.group(1))


def references(d):
    with open(f"{d}/references.csv") as f:
        return {r["policy"].replace(" (this run)", " (run)"): {k: float(v) for k, v in r.items()
                if k != "policy"} for r in csv.DictReader(f)}


def interval(xs):
    n = len(xs)
    m = sum(xs) / n
    if n < 2:
        return m, float("nan")
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1))
    return m, T95.get(n - 1, 1.96) * sd / math.sqrt(n)


def main(argv):
    if "--" not in argv:
        sys.exit(__doc__)
    cut = argv.index("--")
    dirs = {seed_of(d): d for d in argv[:cut]}
    learned = {s: references(d) for s, d in dirs.items()}
    frozen = {seed_of(d): references(d) for d in argv[cut + 1:]}
    seeds = sorted(learned)
    if sorted(frozen) != seeds:
        sys.exit(f"the seeds differ: learned {seeds}, frozen {sorted(frozen)}")
    rows = [("AR-MARL", [learned[s]["ar (run)"] for s in seeds]),
            ("AR-MARL, movement frozen", [frozen[s]["ar (run)"] for s in seeds])]
    for name in ["straight", "heuristic", "oracle_independent", "oracle", "random"]:
        rows.append((name, [learned[s][name] for s in seeds]))
    print(f"seeds {seeds}")
    print("| policy | MSE (m²), mean [95% CI] | median (m) | p95 (m) | misses | score [95% CI] |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, rs in rows:
        m, h = interval([r["mse_m2"] for r in rs])
        sm, sh = interval([r["score"] for r in rs])
        mean = lambda k: sum(r[k] for r in rs) / len(rs)
        ci = lambda a, b, f: f"{a:{f}}" if b == 0 else f"{a:{f}} [{a - b:{f}}, {a + b:{f}}]"
        print(f"| {name} | {ci(m, h, '.1f')} | {mean('error_median_m'):.2f} | "
              f"{mean('error_p95_m'):.2f} | {100 * mean('deadline_miss_rate'):.2f} % | "
              f"{ci(sm, sh, '.3f')} |")
    print()
    print("| paired difference of the MSE (m²) | mean [95% CI] | learned lower in |")
    print("| --- | --- | --- |")
    ar = rows[0][1]
    for name, rs in rows[1:5]:
        d = [a["mse_m2"] - r["mse_m2"] for a, r in zip(ar, rs)]
        m, h = interval(d)
        lower = sum(x < 0 for x in d)
        print(f"| AR-MARL − {name} | {m:.2f} [{m - h:.2f}, {m + h:.2f}] | "
              f"{lower} of {len(d)} seeds |")
    print()
    print("| seed | MSE (m²) | score | misses | predicted MSE (m²) | active UAV to target (m) "
          "| passive UAVs to target (m) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for s in seeds:
        with open(f"{dirs[s]}/final_eval.csv") as f:
            e = {k: float(v) for k, v in next(csv.DictReader(f)).items()}
        r = learned[s]["ar (run)"]
        print(f"| {s} | {r['mse_m2']:.1f} | {r['score']:.3f} | "
              f"{100 * r['deadline_miss_rate']:.2f} % | {e['predicted_mse_m2']:.1f} | "
              f"{e['active_to_target_m']:.0f} | {e['passive_to_target_m']:.0f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
