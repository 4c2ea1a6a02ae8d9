"""The Stone Soup filters compared: Stone Soup's defaults, the check against armarl's
tracker, and the tuning grid (docs/results.md, "A peer on the same data: Stone Soup").

Stone Soup parameterises white-noise acceleration by its spectral density q (m²/s³;
`ConstantVelocity(q)`: `Q = q [[Δt³/3, Δt²/2], [Δt²/2, Δt]]`). armarl's filters take the
acceleration's standard deviation held over a slot; the two give the same velocity
variance per slot at `q = std² Δt`, so armarl's tracker (1 m/s²) is near q = 1 and its IMM's
models (0.1 and 2.5 m/s², turn noise 100°/s²) near q = 0.01, 6.25 and 3 rad²/s³.
"""

from filters import Spec

ON = dict(gate=4.0, reset_trace=1e4, reset_gated=2)  # armarl's gate, loss and reset values

# armarl's tracker in Stone Soup's parts: its motion model (piecewise-constant acceleration,
# 1 m/s²), its gate, loss and reset, its start. It must estimate what the tracker does.
AGREE = [
    Spec("ss-ekf-as-tracker", "ekf", motion="pwa", q=1.0, **ON),
    Spec("ss-ukf-as-tracker", "ukf", motion="pwa", q=1.0, **ON),
]

# Stone Soup's filters in their plain form, in the grid below: its own constant-velocity model
# at armarl's tracker's level of noise, every report fused (no gate), the track never
# dropped, started from the same least-squares fix as armarl's filters; the multiple models
# at armarl's IMM's noise.
DEFAULTS = ["ekf_q1", "ukf_q1", "mm_cv0.01_ct6.25_tn3"]


def round1():
    """The first round of the tuning grid: 13 variants, Stone Soup's plain forms among them
    (ekf_q1, ukf_q1, mm_cv0.01_ct6.25_tn3)."""
    out = [
        Spec("ekf_q1", "ekf", q=1.0),
        Spec("ekf_q1_gated", "ekf", q=1.0, **ON),
        Spec("ekf_q3", "ekf", q=3.0),
        Spec("ekf_q3_gated", "ekf", q=3.0, **ON),
        Spec("ekf_q10_gated", "ekf", q=10.0, **ON),
        Spec("ekf_q3_prior", "ekf", q=3.0, start="prior"),
        Spec("ukf_q1", "ukf", q=1.0),
        Spec("ukf_q3_gated", "ukf", q=3.0, **ON),
    ]
    for cv, ct, tn in ((0.01, 6.25, 3.0), (0.01, 1.0, 1.0), (0.1, 6.25, 3.0), (0.01, 6.25, 0.3),
                       (0.01, 12.0, 3.0)):
        out.append(Spec(f"mm_cv{cv:g}_ct{ct:g}_tn{tn:g}", "mm", q=cv, ct_q=ct, turn_q=tn,
                        stay=0.85, particles=1000, reset_trace=1e4))
    return out


def round2():
    """The second round: lower noise for the Gaussian filters, and the particle filter with
    5000 particles resampled only when the weight is on fewer than half (round 1's particle
    filters lost the target where the Gaussian ones held it: impoverishment)."""
    out = [
        Spec("ekf_q0.3_gated", "ekf", q=0.3, **ON),
        Spec("ukf_q1_gated", "ukf", q=1.0, **ON),
    ]
    for cv, ct, tn in ((0.01, 6.25, 0.3), (0.01, 6.25, 3.0), (0.01, 2.5, 1.0), (0.1, 6.25, 1.0)):
        out.append(Spec(f"mm5k_cv{cv:g}_ct{ct:g}_tn{tn:g}", "mm", q=cv, ct_q=ct, turn_q=tn,
                        stay=0.85, particles=5000, resample="ess", reset_trace=1e4))
    return out


def grid():
    """Both rounds."""
    return round1() + round2()


def by_name():
    return {s.name: s for s in AGREE + grid()}


def select(names):
    """The specs named, or a group: `agree`, `defaults`, `grid`, `grid:KIND`."""
    table = by_name()
    out = []
    for n in names:
        if n == "agree":
            out += AGREE
        elif n == "defaults":
            out += [table[d] for d in DEFAULTS]
        elif n in ("grid", "round1", "round2"):
            out += {"grid": grid, "round1": round1, "round2": round2}[n]()
        elif n.startswith("grid:"):
            out += [s for s in grid() if s.kind == n[5:]]
        elif n in table:
            out.append(table[n])
        else:
            raise SystemExit(f"--filters: no filter or group {n!r} (groups: agree, defaults, grid, round1, round2, grid:ekf|ukf|mm)")
    return out
