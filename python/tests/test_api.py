"""The env is a PettingZoo ParallelEnv: PettingZoo's own checks, its spaces and seeding."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import armarl


def test_pettingzoo_parallel_api_test_passes_on_the_default_world():
    parallel_api_test(armarl.parallel_env(seed=1), num_cycles=100)


def test_pettingzoo_seed_test_same_seed_same_observations_rewards_and_infos():
    parallel_seed_test(lambda: armarl.parallel_env(seed=1))


def test_the_default_world_has_five_agents_with_the_cluster_s_action_sets():
    env = armarl.parallel_env()
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2", "uav_3", "uav_4"]
    # 5 heading changes × 5 climbs; a passive UAV also picks one of 32 ports.
    assert env.action_space("uav_0").n == 25
    assert all(env.action_space(f"uav_{k}").n == 800 for k in range(1, 5))
    assert env.core.action_parts() == (25, 32)
    obs, infos = env.reset(seed=1)
    for a in env.possible_agents:
        assert obs[a].dtype == np.float32
        assert obs[a].shape == env.observation_space(a).shape
        assert env.observation_space(a).contains(obs[a])
        assert infos[a]["slot"] == 0


def test_an_episode_lasts_the_config_s_slots_and_its_last_slot_is_terminal(small):
    env = armarl.parallel_env(small, seed=1)
    env.reset(seed=1)
    steps = 0
    while env.agents:
        obs, rew, term, trunc, infos = env.step({a: 0 for a in env.agents})
        steps += 1
        assert set(rew) == set(env.possible_agents)
        assert len(set(rew.values())) == 1, "every agent gets the team reward"
        assert all(np.isfinite(v) for v in rew.values())
        assert not any(trunc.values())
        assert all(term.values()) == (steps == 10)
        info = infos["uav_0"]
        assert info["slot"] == steps - 1
        assert info["error_m"] >= 0
        assert 0 <= info["reports_delivered"] <= 4
        assert info["deadline_misses"] + info["reports_delivered"] == 4
    assert steps == 10 and env.agents == []


def test_the_state_holds_every_uav_s_kinematics_and_the_estimate_but_not_the_truth():
    env = armarl.parallel_env(seed=1)
    obs, infos = env.reset(seed=1)
    s = env.state()
    assert s.shape == env.state_space.shape == (5 * 6 + 4,)
    for k in range(5):
        np.testing.assert_array_equal(s[6 * k : 6 * k + 6], obs[f"uav_{k}"][:6])
    low, high = env.core.box()
    est = (np.array(env.estimate) - np.array(low)) / (np.array(high) - np.array(low))
    np.testing.assert_array_equal(s[30:33], est.astype(np.float32))
    assert s[-1] == 0.0  # slot 0 of 25
    env.step({a: 0 for a in env.agents})
    assert env.state()[-1] == np.float32(1 / 25)


def test_reset_with_a_seed_replays_the_same_episode_and_without_plays_the_next():
    env = armarl.parallel_env(seed=5)
    first, _ = env.reset(seed=5)
    second, infos = env.reset()
    assert infos["uav_0"]["episode"] == ("train", 1)
    again, infos = env.reset(seed=5)
    assert infos["uav_0"]["episode"] == ("train", 0)
    for a in env.possible_agents:
        np.testing.assert_array_equal(first[a], again[a])
    assert any(not np.array_equal(first[a], second[a]) for a in env.possible_agents)
    other, _ = env.reset(seed=6)
    assert any(not np.array_equal(first[a], other[a]) for a in env.possible_agents)


def test_the_final_stream_is_the_same_for_every_seed():
    a, _ = armarl.parallel_env(seed=1).reset(options={"stream": "final", "episode": 2})
    b, _ = armarl.parallel_env(seed=9).reset(options={"stream": "final", "episode": 2})
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_observations_carry_the_bs_estimate_relative_to_each_uav():
    env = armarl.parallel_env(seed=1)
    obs, infos = env.reset(seed=1)
    low, high = (np.array(b) for b in env.core.box())
    for _ in range(3):
        u = (np.array(env.estimate) - low) / (high - low)
        for a in env.possible_agents:
            o = obs[a]
            # (û − q)/box_size, computed as the agent computes it: in f64 from its own
            # normalised position, then stored as f32.
            want = (u - o[:3].astype(np.float64)).astype(np.float32)
            np.testing.assert_array_equal(o[-3:], want)
        obs, _, _, _, infos = env.step({a: 0 for a in env.agents})
        assert infos["uav_0"]["estimate"] == env.estimate


def test_render_gives_a_summary_of_the_slot():
    env = armarl.parallel_env(seed=1, render_mode="ansi")
    env.reset(seed=1)
    env.step({a: 0 for a in env.agents})
    text = env.render()
    assert "slot 1/25" in text and "uav_4 passive" in text and "mean error" in text
    with pytest.raises(ValueError, match="render_mode 'rgb' is not one of"):
        armarl.parallel_env(render_mode="rgb")


def test_the_tutorial_learner_trains_and_is_scored(tmp_path):
    """python/examples/independent_q.py, on the small world: the loop a newcomer copies."""
    import pathlib
    import subprocess
    import sys

    from conftest import SMALL_TOML

    config = tmp_path / "small.toml"
    config.write_text(SMALL_TOML)
    example = pathlib.Path(__file__).resolve().parents[1] / "examples" / "independent_q.py"
    done = subprocess.run(
        [sys.executable, str(example), "--episodes", "20", "--config", str(config)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "episode 20/20" in done.stdout
    assert "independent linear Q" in done.stdout and "score:" in done.stdout


def test_the_space_dicts_hold_the_same_objects_as_the_space_methods():
    env = armarl.parallel_env()
    for a in env.possible_agents:
        assert env.observation_spaces[a] is env.observation_space(a)
        assert env.action_spaces[a] is env.action_space(a)
