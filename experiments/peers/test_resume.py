"""A run interrupted mid-training and started again ends as the uninterrupted run does.

    /work/venv-peers/bin/python experiments/peers/test_resume.py [--algo qmix]

Trains a tiny experiment (3 collection batches of 250 frames, 5 optimizer steps each: not
a result) twice with ``run.py``: once straight through, once ended abruptly during its
third batch (``--exit-after-frames 500``, after the second batch's checkpoint) and then
started again with the same command. Asserts that the second went on from the checkpoint
(``resumed_at_frames``) and that both end with the same policy (every tensor equal), the
same final score and the same learning curve (QMIX, VDN and IQL bit for bit; MAPPO and
IPPO within a few float32 ulps of their weights, with the same score and curve).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

import torch

HERE = os.path.dirname(os.path.abspath(__file__))


def run(out, algo, extra=()):
    cmd = [
        sys.executable, os.path.join(HERE, "run.py"), "--algo", algo, "--seed", "3", "--budget", "750",
        "--frames-per-batch", "250", "--n-envs", "2", "--optimizer-steps", "5", "--curve-episodes", "3",
        "--out", out, *extra,
    ]
    return subprocess.run(cmd, capture_output=True, text=True)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--algo", default="qmix")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        whole, cut = os.path.join(tmp, "whole"), os.path.join(tmp, "cut")
        r = run(whole, args.algo)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        r = run(cut, args.algo, ["--exit-after-frames", "500"])
        assert r.returncode == 75, f"expected the abrupt exit, got {r.returncode}: {r.stderr[-2000:]}"
        assert not os.path.exists(os.path.join(cut, "result.json"))
        r = run(cut, args.algo)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        assert "resuming from" in r.stdout, r.stdout[-2000:]
        a, b = (json.load(open(os.path.join(d, "result.json"))) for d in (whole, cut))
        assert b["resumed_at_frames"] == [500], b["resumed_at_frames"]
        assert a["resumed_at_frames"] == []
        for k in ("score", "mse_m2", "error_median_m", "deadline_miss_rate", "frames"):
            assert a[k] == b[k], (k, a[k], b[k])
        strip = lambda c: [{k: v for k, v in pt.items() if not k.startswith("wall")} for pt in c]  # noqa: E731
        assert strip(a["curve"]) == strip(b["curve"]), (a["curve"], b["curve"])
        pa = torch.load(os.path.join(whole, "policy.pt"))
        pb = torch.load(os.path.join(cut, "policy.pt"))
        assert pa.keys() == pb.keys()
        # off-policy learners (QMIX, VDN, IQL) end bit for bit; the on-policy ones (MAPPO,
        # IPPO) end with the same score and curve and weights within a few float32 ulps (the
        # minibatches' sums come in another order after the restart)
        exact = args.algo in ("qmix", "vdn", "iql")
        for k in pa:
            if not isinstance(pa[k], torch.Tensor):
                assert pa[k] == pb[k], k
            elif exact:
                assert torch.equal(pa[k], pb[k]), k
            else:
                scale = float(pa[k].abs().max()) or 1.0
                assert float((pa[k] - pb[k]).abs().max()) <= 1e-6 * scale, (k, float((pa[k] - pb[k]).abs().max()))
        print(f"{args.algo}: resumed at 500 frames, ends as the uninterrupted run: score {a['score']:.4f}, "
              f"{len(pa)} entries of the policy equal")


if __name__ == "__main__":
    main()
