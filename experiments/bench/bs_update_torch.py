"""One BS update of the default preset's `ar` scheme in PyTorch beside ours, in one run.

    cargo build --release -p armarl-bs-coordinator --example bs_update_reference
    python3 experiments/bench/bs_update_torch.py [--rounds 7] [--updates 30] [--threads 1]

The example writes a fresh learner (`bs.safetensors`), the `bs_update` benchmark's inputs
and our loss and gradients on them. This script builds the same coordinator and mixer in
PyTorch from those weights and first checks that it computes the same loss, `dL/dQ_k` and
`dL/dchi_k` (it stops if not). Then it alternates the two: each round times `--updates`
whole updates of ours (the example's `--time`) and of PyTorch's (target forward, online
forward, the weighted TD loss, backward, gradient clipping, Adam), and prints the medians
and the ratio. PyTorch runs on `--threads` threads (ours on one).
"""

import argparse
import json
import math
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "target/release/examples/bs_update_reference"


def load_safetensors(path):
    raw = path.read_bytes()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8 : 8 + n])
    body = raw[8 + n :]
    out = {}
    for name, meta in header.items():
        if name == "__metadata__" or meta["dtype"] != "F32":
            continue
        lo, hi = meta["data_offsets"]
        out[name] = torch.from_numpy(
            np.frombuffer(body[lo:hi], dtype="<f4").reshape(meta["shape"]).copy()
        )
    return out


class Net(torch.nn.Module):
    """The coordinator and the mixer, with their parameters named as in the checkpoint."""

    def __init__(self, weights, prefix, ref):
        super().__init__()
        self.ref = ref
        self.p = torch.nn.ParameterDict()
        for name, value in weights.items():
            if name.startswith(prefix) and (
                name[len(prefix) :].startswith("coordinator.")
                or name[len(prefix) :].startswith("mixer.")
            ):
                key = name[len(prefix) :].replace(".", "__")
                self.p[key] = torch.nn.Parameter(value.clone())
        b, t, k = ref["batch"], ref["slots"], ref["agents"]
        band = ref["band"]
        slot = torch.arange(t).repeat_interleave(k)
        # A token at slot s sees every agent's tokens of slots s-band+1 ..= s.
        diff = slot[:, None] - slot[None, :]
        self.register_buffer("mask", (diff < 0) | (diff >= band))

    def w(self, name):
        return self.p[name.replace(".", "__")]

    def linear(self, name, x):
        return F.linear(x, self.w(name + ".weight"), self.w(name + ".bias"))

    def ln(self, name, x):
        return F.layer_norm(
            x, (x.shape[-1],), self.w(name + ".weight"), self.w(name + ".bias"), 1e-5
        )

    def coordinator(self, chi):
        r = self.ref
        b, t, k, d, heads = r["batch"], r["slots"], r["agents"], r["dim"], r["heads"]
        dh = d // heads
        x0 = self.linear("coordinator.input", chi)  # [B, T, K, D]
        x0 = (
            x0
            + self.w("coordinator.agent_embedding")[None, None, :, :]
            + self.w("coordinator.slot_embedding")[None, :, None, :]
        )
        a = self.ln("coordinator.ln1", x0).reshape(b, t * k, d)
        split = lambda y: y.reshape(b, t * k, heads, dh).transpose(1, 2)
        q = split(self.linear("coordinator.attention.q", a))
        kk = split(self.linear("coordinator.attention.k", a))
        v = split(self.linear("coordinator.attention.v", a))
        scores = (q @ kk.transpose(-1, -2)) / math.sqrt(dh)
        scores = scores.masked_fill(self.mask, float("-inf"))
        o = (scores.softmax(-1) @ v).transpose(1, 2).reshape(b, t * k, d)
        att = self.linear("coordinator.attention.out", o).reshape(b, t, k, d)
        x1 = x0 + att
        f1 = F.relu(self.linear("coordinator.ffn1", self.ln("coordinator.ln2", x1)))
        x2 = x1 + self.linear("coordinator.ffn2", f1)
        r1 = F.relu(self.linear("coordinator.readout1", x2.reshape(b * t, k * d)))
        return self.linear("coordinator.readout2", r1)  # Omega [B*T, D]

    def mixer(self, q, s):
        k, e = self.ref["agents"], self.ref["embed"]
        w1 = self.linear("mixer.hyper_w1", s).abs().reshape(-1, k, e)
        b1 = self.linear("mixer.hyper_b1", s)
        hidden = F.elu(torch.einsum("nk,nke->ne", q, w1) + b1)
        w2 = self.linear("mixer.hyper_w2", s).abs()
        value = self.linear("mixer.v2", F.relu(self.linear("mixer.v1", s)))[:, 0]
        return (hidden * w2).sum(-1) + value

    def forward(self, q, chi):
        return self.mixer(q, self.coordinator(chi))


def weighted_td(q_g, q_g_t, rewards, ref):
    """mean_n w_n (q_n - y_n)^2, y = r + gamma q_target(next) inside an episode."""
    b, t = ref["batch"], ref["slots"]
    nxt = torch.zeros_like(q_g_t).reshape(b, t)
    nxt[:, :-1] = q_g_t.reshape(b, t)[:, 1:]
    y = rewards + ref["gamma"] * nxt.reshape(-1)
    diff = q_g - y
    w = torch.where(diff < 0, torch.ones_like(diff), torch.full_like(diff, ref["delta"]))
    return (w * diff * diff).mean()


def inputs(dir, ref):
    b, t, k, h = ref["batch"], ref["slots"], ref["agents"], ref["chi"]
    data = np.fromfile(dir / "inputs.bin", dtype="<f4")
    rows = b * t
    rewards, at = torch.from_numpy(data[:rows].copy()), rows
    parts = []
    for _ in range(k):
        agent = []
        for n in (rows, rows * h, rows, rows * h):
            agent.append(torch.from_numpy(data[at : at + n].copy()))
            at += n
        parts.append(agent)
    q = torch.stack([p[0] for p in parts], -1)  # [B*T, K]
    chi = torch.stack([p[1].reshape(b, t, h) for p in parts], 2)  # [B, T, K, H]
    qt = torch.stack([p[2] for p in parts], -1)
    chit = torch.stack([p[3].reshape(b, t, h) for p in parts], 2)
    return rewards, q, chi, qt, chit


def check(online, target, data, ref):
    rewards, q, chi, qt, chit = data
    q = q.clone().requires_grad_(True)
    chi = chi.clone().requires_grad_(True)
    with torch.no_grad():
        q_g_t = target(qt, chit)
    loss = weighted_td(online(q, chi), q_g_t, rewards, ref)
    loss.backward()
    dq_ref = torch.tensor(ref["dq"]).T  # [B*T, K]
    k, h = ref["agents"], ref["chi"]
    b, t = ref["batch"], ref["slots"]
    dchi_ref = torch.stack(
        [torch.tensor(ref["dchi"][a]).reshape(b, t, h) for a in range(k)], 2
    )
    rel = lambda a, r: float((a - r).abs().max() / r.abs().max())
    got = {
        "loss": abs(loss.item() - ref["loss"]) / abs(ref["loss"]),
        "dQ": rel(q.grad, dq_ref),
        "dchi": rel(chi.grad, dchi_ref),
    }
    print("PyTorch against ours, largest difference relative to the largest value:")
    for name, v in got.items():
        print(f"  {name}: {v:.2e}")
    if max(got.values()) > 1e-4:
        sys.exit("the two do not compute the same update: no timing")


def torch_update(online, target, opt, data, ref):
    rewards, q, chi, qt, chit = data
    q = q.clone().requires_grad_(True)
    chi = chi.clone().requires_grad_(True)
    with torch.no_grad():
        q_g_t = target(qt, chit)
    opt.zero_grad(set_to_none=False)
    loss = weighted_td(online(q, chi), q_g_t, rewards, ref)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(online.parameters(), ref["grad_clip"])
    opt.step()
    return q.grad, chi.grad


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--updates", type=int, default=30)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        dir = Path(tmp)
        subprocess.run([str(EXAMPLE), str(dir)], check=True, capture_output=True)
        ref = json.loads((dir / "reference.json").read_text())
        weights = load_safetensors(dir / "bs.safetensors")
        online = Net(weights, "", ref)
        target = Net(weights, "target.", ref)
        data = inputs(dir, ref)
        check(online, target, data, ref)
        opt = torch.optim.Adam(online.parameters(), lr=ref["lr"], eps=1e-8)
        ours, theirs = [], []
        for _ in range(5):
            torch_update(online, target, opt, data, ref)
        for r in range(args.rounds):
            out = subprocess.run(
                [str(EXAMPLE), str(dir), "--time", str(args.updates)],
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            ours.append(float(out.split("median_s")[1]))
            times = []
            for _ in range(args.updates):
                t0 = time.perf_counter()
                torch_update(online, target, opt, data, ref)
                times.append(time.perf_counter() - t0)
            theirs.append(statistics.median(times))
            print(f"round {r + 1}: ours {ours[-1] * 1e3:.2f} ms, PyTorch {theirs[-1] * 1e3:.2f} ms")
        a, b = statistics.median(ours), statistics.median(theirs)
        print(
            f"median over {args.rounds} rounds of {args.updates} updates: ours {a * 1e3:.2f} ms, "
            f"PyTorch {torch.__version__} on {args.threads} thread(s) {b * 1e3:.2f} ms; "
            f"ours / PyTorch = {a / b:.2f}"
        )


if __name__ == "__main__":
    main()
