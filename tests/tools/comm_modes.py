#!/usr/bin/env python3
"""Every communication mode measured under results/comm-*: its traffic (`armarl
comm-report --json` on its seed-11 run) and its final MSE against the exact f32 split's,
paired over seeds 11-20 (the mean relative difference and its 95 % t-interval, as the
experiments' claims tables compute them). Prints the Markdown table of docs/comm.md.

    python3 tests/tools/comm_modes.py [ARMARL_BINARY]   (default target/release/armarl)

Run from the repository's root."""
import json, glob, re, subprocess, statistics, sys
BIN = sys.argv[1] if len(sys.argv) > 1 else 'target/release/armarl'
R = 'results'
def runs(exp):
    out = {}
    for d in glob.glob(f'{R}/{exp}/*/'):
        c = open(d + 'config.toml').read()
        seed = int(re.search(r'^seed = (\d+)', c, re.M).group(1))
        key = (re.search(r'^precision = "(\w+)"', c, re.M) or [None, 'f32'])[1], \
              int(re.search(r'^update_every = (\d+)', c, re.M).group(1)) if re.search(r'^update_every', c, re.M) else 1, \
              int(re.search(r'^batch_episodes = (\d+)', c, re.M).group(1)), \
              (re.search(r'^split = "(\w+)"', c, re.M) or [None, 'exact'])[1], \
              int(re.search(r'^buffer_episodes = (\d+)', c, re.M).group(1))
        out.setdefault(key, {})[seed] = d
    return out
allruns = {}
for exp in ['comm-precision', 'comm-update-every', 'comm-batch', 'comm-acting', 'comm-acting-fresh']:
    for k, v in runs(exp).items():
        allruns.setdefault(k, {}).update(v)
def mse(d):
    lines = open(d + 'final_eval.csv').read().splitlines()
    h = lines[0].split(','); v = lines[1].split(',')
    return float(v[h.index('mse_m2')])
base = allruns[('f32', 1, 32, 'exact', 5000)]
T975 = {9: 2.262, 8: 2.306, 4: 2.776}
print('| precision | every | B | split | replay | band kB/update | uplink MB/agent (run) | deadline s | Shannon s | 3GPP s | interval s | MSE m² mean | vs exact f32 % [95%] |')
for k in sorted(allruns, key=lambda k: (k[3] != 'exact', ['f32','bf16','int8'].index(k[0]), k[1], -k[2], -k[4])):
    seeds = allruns[k]
    d = seeds.get(11) or next(iter(seeds.values()))
    r = json.loads(subprocess.run([BIN, 'comm-report', '--json', d], capture_output=True, text=True).stdout)
    up = max(a['up_bytes'] for a in r['per_agent'])
    rates = [m['band_s'] for m in r['rates']]
    f = lambda x: 'n/a' if x is None else f'{x:.1f}'
    diffs = [100 * (mse(seeds[s]) - mse(base[s])) / mse(base[s]) for s in seeds if s in base and s >= 11]
    m = statistics.mean(mse(seeds[s]) for s in seeds if s >= 11)
    if len(diffs) > 1:
        mu = statistics.mean(diffs); h = T975.get(len(diffs) - 1, 2.262) * statistics.stdev(diffs) / len(diffs) ** 0.5
        cmp = f'{mu:+.1f} [{mu-h:+.1f}, {mu+h:+.1f}] (n={len(diffs)})'
    else:
        cmp = '—'
    print(f"| {k[0]} | {k[1]} | {k[2]} | {k[3]} | {k[4]} | {r['band_bytes']/1e3:.1f} | {up*r['updates']/1e6:.1f} | {f(rates[0])} | {f(rates[1])} | {f(rates[2])} | {r['update_interval_s']:.0f} | {m:.1f} | {cmp} |")
