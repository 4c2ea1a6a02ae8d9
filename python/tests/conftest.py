"""Shared fixtures: a small config, and one small run trained by the `armarl` binary
(the cluster of processes), whose files the parity tests compare the package with."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

#: A small world: 10 slots, 3 headings, 4 ports, 5 final episodes (the default preset
#: otherwise).
SMALL = {
    "motion": {
        "episode_slots": 10,
        "heading_changes_deg": [-30.0, 0.0, 30.0],
        "climb_angles_deg": [0.0],
    },
    "fas": {"ports": 4},
    "learning": {"hidden": 16, "coordinator_dim": 16, "mixer_embed": 8, "batch_episodes": 4},
    "epochs": {"count": 2, "train_episodes": 6, "eval_episodes": 3, "final_episodes": 5},
}

SMALL_TOML = """preset = "default"
[motion]
episode_slots = 10
heading_changes_deg = [-30.0, 0.0, 30.0]
climb_angles_deg = [0.0]
[fas]
ports = 4
[learning]
hidden = 16
coordinator_dim = 16
mixer_embed = 8
batch_episodes = 4
[epochs]
count = 2
train_episodes = 6
eval_episodes = 3
final_episodes = 5
"""


def armarl_bin() -> pathlib.Path:
    """The `armarl` binary: $ARMARL_BIN, else the workspace's release build."""
    path = pathlib.Path(os.environ.get("ARMARL_BIN", ROOT / "target" / "release" / "armarl"))
    if not path.is_file():
        pytest.fail(
            f"the armarl binary is not at {path}: build it with `cargo build --release` "
            "or set ARMARL_BIN"
        )
    return path


@pytest.fixture
def small():
    """The small config, as a fresh dict."""
    import copy

    return copy.deepcopy(SMALL)


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory):
    """A run of the small config, seed 3, trained as a cluster of processes."""
    root = tmp_path_factory.mktemp("run")
    config = root / "small.toml"
    config.write_text(SMALL_TOML)
    out = root / "run"
    done = subprocess.run(
        [str(armarl_bin()), "train", "--config", str(config), "--seed", "3", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, f"armarl train failed:\n{done.stdout}\n{done.stderr}"
    return out
