"""Stone Soup's filters on the streams armarl recorded, beside armarl's own estimators.

    python run.py agree STREAMS...
        Stone Soup's EKF and UKF built as armarl's tracker (its motion model, gate, loss,
        reset and start) against the tracker's estimates in the file, slot by slot.
    python run.py score --filters NAMES --out CSV [--max-episodes N] [--policies P,Q] [--jobs J] STREAMS...
        Each filter's MSE per episode (rows also for armarl's estimators in the files and the
        world's floor), into CSV (which must not exist).
    python run.py tuning CSV... --out PREFIX
        Ranks the filters of a tuning CSV: the geometric mean of the cells (point × policy,
        each the mean over its seeds and episodes); PREFIX.csv and PREFIX.md.
    python run.py final CSV... --out PREFIX
        Each point × policy × estimator: MSE, its 95 % Student-t interval over the episodes,
        the floor; PREFIX.csv and PREFIX.md.
"""

import argparse
import csv
import math
import os
import sys
from collections import defaultdict
from multiprocessing import Pool

import numpy as np
from scipy import stats

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import filters  # noqa: E402
import specs  # noqa: E402
import streams  # noqa: E402

KEYS = ["trajectory", "speed_mps", "policy", "seed", "episodes", "episode"]
ORDER = {"c_line": 0, "uniform_circle": 1, "s_line": 2}
LABEL = {"c_line": "C line", "uniform_circle": "circle", "s_line": "S line"}


def load(paths, max_episodes=None, policies=None):
    out = []
    for p in paths:
        eps = streams.read(p)
        if max_episodes is not None:
            eps = [e for e in eps if e.episode < max_episodes]
        if policies is not None:
            eps = [e for e in eps if e.policy in policies]
        out += eps
    return out


def _mse(est, truth):
    return float(np.mean(np.sum((np.asarray(est) - np.asarray(truth)) ** 2, axis=1)))


def _score(job):
    episode, spec = job
    return episode.key, spec.name, _mse(filters.estimates(episode, spec), episode.truth)


def cmd_agree(args):
    eps = load(args.streams, args.max_episodes)
    for spec in specs.AGREE:
        gaps, ours, theirs = [], [], []
        for e in eps:
            est = filters.estimates(e, spec)
            tracker = np.array(e.armarl["tracker"])
            gaps.append(np.linalg.norm(est - tracker, axis=1))
            theirs.append(_mse(est, e.truth))
            ours.append(_mse(tracker, e.truth))
        g = np.concatenate(gaps)
        print(f"{spec.name}: {len(eps)} episodes, {g.size} slots; |Stone Soup − tracker| (m): "
              f"median {np.median(g):.3g}, p99 {np.quantile(g, 0.99):.3g}, max {g.max():.3g}; "
              f"MSE {np.mean(theirs):.4f} against the tracker's {np.mean(ours):.4f} m²")


def _new_file(path):
    if os.path.exists(path):
        raise SystemExit(f"--out {path}: exists; it is not overwritten")
    return open(path, "x", newline="")


def cmd_score(args):
    chosen = specs.select(args.filters.split(","))
    eps = load(args.streams, args.max_episodes, args.policies and args.policies.split(","))
    with _new_file(args.out) as f:
        w = csv.writer(f)
        w.writerow(KEYS + ["estimator", "mse_m2", "floor_mse_m2"])
        floor = {e.key: float(np.mean(e.floor_mse_m2)) for e in eps}
        for e in eps:
            for name, est in e.armarl.items():
                w.writerow(list(e.key) + [f"armarl-{name}", _mse(est, e.truth), floor[e.key]])
        jobs = [(e, s) for s in chosen for e in eps]
        with Pool(args.jobs) as pool:
            for done, (key, name, mse) in enumerate(pool.imap(_score, jobs, chunksize=8), start=1):
                w.writerow(list(key) + [name, mse, floor[key]])
                if done % 500 == 0:
                    print(f"{done}/{len(jobs)}", file=sys.stderr, flush=True)


def read_scores(paths):
    rows = []
    for path in paths:
        with open(path, newline="") as f:
            rows += list(csv.DictReader(f))
    for r in rows:
        for k in ("speed_mps", "mse_m2", "floor_mse_m2"):
            r[k] = float(r[k])
    return rows


def _point(r):
    return (ORDER[r["trajectory"]], r["speed_mps"])


def cmd_tuning(args):
    rows = read_scores(args.csv)
    cells = defaultdict(list)  # (estimator, point, policy) -> episode MSEs over seeds
    for r in rows:
        cells[(r["estimator"], _point(r), r["policy"])].append(r["mse_m2"])
    names = sorted({k[0] for k in cells})
    points = sorted({k[1] for k in cells})
    policies = sorted({k[2] for k in cells})
    ranked = []
    for n in names:
        m = {(p, pol): float(np.mean(cells[(n, p, pol)])) for p in points for pol in policies}
        geo = math.exp(np.mean([math.log(v) for v in m.values()]))
        below = all(m[(p, "oracle")] < m[(p, "straight")] for p in points) if "oracle" in policies else None
        ranked.append((geo, n, m, below))
    ranked.sort()
    with _new_file(args.out + ".csv") as f:
        w = csv.writer(f)
        w.writerow(["estimator", "geo_mean_m2", "oracle_below_straight_everywhere"]
                   + [f"{list(ORDER)[t]} {v:g} {pol}" for (t, v) in points for pol in policies])
        for geo, n, m, below in ranked:
            w.writerow([n, f"{geo:.3f}", below] + [f"{m[(p, pol)]:.3f}" for p in points for pol in policies])
    with _new_file(args.out + ".md") as f:
        head = [f"{LABEL[list(ORDER)[t]]} {v:g}" for (t, v) in points]
        f.write(f"MSE (m²), {' / '.join(sorted(policies))}, each the mean over its seeds' episodes\n\n")
        f.write("| filter | geo. mean | " + " | ".join(head) + " |\n")
        f.write("| --- " * (len(head) + 2) + "|\n")
        for geo, n, m, below in ranked:
            cells_txt = [" / ".join(f"{m[(p, pol)]:.0f}" for pol in sorted(policies))
                         for p in points]
            f.write(f"| {n} | {geo:.1f} | " + " | ".join(cells_txt) + " |\n")
    for geo, n, _, below in ranked:
        print(f"{geo:10.2f}  {n}  oracle<straight everywhere: {below}")


def interval(x):
    x = np.asarray(x, dtype=float)
    m = float(np.mean(x))
    if len(x) < 2:
        return m, math.nan, math.nan
    h = float(stats.t.ppf(0.975, len(x) - 1) * np.std(x, ddof=1) / math.sqrt(len(x)))
    return m, m - h, m + h


def cmd_final(args):
    rows = read_scores(args.csv)
    cells = defaultdict(list)
    floors = defaultdict(list)
    for r in rows:
        cells[(_point(r), r["policy"], r["estimator"])].append(r["mse_m2"])
        floors[(_point(r), r["policy"])].append(r["floor_mse_m2"])
    names = sorted({k[2] for k in cells}, key=lambda n: (not n.startswith("armarl"), n))
    with _new_file(args.out + ".csv") as f:
        w = csv.writer(f)
        w.writerow(["trajectory", "speed_mps", "policy", "estimator", "episodes", "mse_m2", "ci95_low",
                    "ci95_high", "floor_mse_m2", "mse_over_floor"])
        for (p, pol, n) in sorted(cells, key=lambda k: (k[0], k[1], names.index(k[2]))):
            m, lo, hi = interval(cells[(p, pol, n)])
            fl = float(np.mean(floors[(p, pol)]))
            w.writerow([list(ORDER)[p[0]], p[1], pol, n, len(cells[(p, pol, n)]), f"{m:.4f}", f"{lo:.4f}",
                        f"{hi:.4f}", f"{fl:.4f}", f"{m / fl:.4f}"])
    with _new_file(args.out + ".md") as f:
        for pol in sorted({k[1] for k in cells}, key=lambda s: ["straight", "oracle", "heuristic"].index(s)
                          if s in ("straight", "oracle", "heuristic") else 9):
            f.write(f"\n**{pol}** — MSE (m²) [95 % CI over the episodes]\n\n")
            f.write("| point | floor | " + " | ".join(names) + " |\n")
            f.write("| --- " * (len(names) + 2) + "|\n")
            for p in sorted({k[0] for k in cells}):
                txt = []
                for n in names:
                    if (p, pol, n) not in cells:
                        txt.append("—")
                        continue
                    m, lo, hi = interval(cells[(p, pol, n)])
                    txt.append(f"{m:.1f} [{lo:.1f}, {hi:.1f}]")
                fl = float(np.mean(floors[(p, pol)]))
                f.write(f"| {LABEL[list(ORDER)[p[0]]]} {p[1]:g} | {fl:.1f} | " + " | ".join(txt) + " |\n")
        goal(f, cells_by_episode(rows), floors)
    print(open(args.out + ".md").read())


def cells_by_episode(rows):
    out = defaultdict(dict)  # (point, policy) -> estimator -> {episode key: MSE}
    for r in rows:
        out[(_point(r), r["policy"])].setdefault(r["estimator"], {})[tuple(r[k] for k in KEYS)] = r["mse_m2"]
    return out


def goal(f, cells, floors):
    """The issue's goal per point and policy: armarl's tracker and IMM against the Stone Soup
    filter with the lowest MSE there, paired by episode."""
    f.write("\n**The goal** — armarl's estimator minus Stone Soup's best filter at the point, "
            "MSE (m²) paired by episode [95 % CI]; MSE ÷ floor\n\n")
    f.write("| policy | point | Stone Soup's best | its MSE | tracker − best | imm − best | "
            "tracker ÷ floor | imm ÷ floor | best ÷ floor |\n")
    f.write("| --- " * 9 + "|\n")
    for (p, pol) in sorted(cells, key=lambda k: (k[1] != "straight", k[1], k[0])):
        by = cells[(p, pol)]
        theirs = {n: float(np.mean(list(v.values()))) for n, v in by.items() if not n.startswith("armarl")}
        if not theirs or "armarl-tracker" not in by:
            continue
        best = min(theirs, key=theirs.get)
        fl = float(np.mean(floors[(p, pol)]))
        diffs = []
        for ours in ("armarl-tracker", "armarl-imm"):
            keys = sorted(by[best])
            m, lo, hi = interval([by[ours][k] - by[best][k] for k in keys])
            diffs.append(f"{m:+.2f} [{lo:+.2f}, {hi:+.2f}]")
        ratio = [float(np.mean(list(by[n].values()))) / fl for n in ("armarl-tracker", "armarl-imm", best)]
        f.write(f"| {pol} | {LABEL[list(ORDER)[p[0]]]} {p[1]:g} | {best} | {theirs[best]:.1f} | "
                + " | ".join(diffs) + " | " + " | ".join(f"{x:.2f}" for x in ratio) + " |\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("agree")
    a.add_argument("streams", nargs="+")
    a.add_argument("--max-episodes", type=int)
    s = sub.add_parser("score")
    s.add_argument("streams", nargs="+")
    s.add_argument("--filters", required=True)
    s.add_argument("--out", required=True)
    s.add_argument("--max-episodes", type=int)
    s.add_argument("--policies", help="only these policies' episodes (comma-separated)")
    s.add_argument("--jobs", type=int, default=2)
    for name in ("tuning", "final"):
        t = sub.add_parser(name)
        t.add_argument("csv", nargs="+")
        t.add_argument("--out", required=True)
    args = ap.parse_args()
    if getattr(args, "max_episodes", None) is not None and args.max_episodes < 1:
        ap.error(f"--max-episodes {args.max_episodes}: at least 1")
    if getattr(args, "jobs", 1) < 1:
        ap.error(f"--jobs {args.jobs}: at least 1")
    {"agree": cmd_agree, "score": cmd_score, "tuning": cmd_tuning, "final": cmd_final}[args.cmd](args)


if __name__ == "__main__":
    main()
