"""Bad input gets a clear exception that names what was wrong, and leaves the env usable."""

import math

import numpy as np
import pytest

import armarl


def actions(env, **override):
    a = {agent: 0 for agent in env.possible_agents}
    a.update(override)
    return a


@pytest.fixture
def env():
    e = armarl.parallel_env(seed=1)
    e.reset(seed=1)
    return e


def still_usable(env):
    """The env steps on after the error, from the slot it was in."""
    before = env.state()
    obs, rew, term, trunc, infos = env.step(actions(env))
    assert infos["uav_0"]["slot"] == round(float(before[-1]) * 25)
    return obs


def test_a_missing_agent_s_action_is_named(env):
    a = actions(env)
    del a["uav_3"]
    with pytest.raises(ValueError, match="no action for uav_3"):
        env.step(a)
    still_usable(env)


def test_an_unknown_agent_is_named(env):
    with pytest.raises(ValueError, match=r"unknown agents \['uav_9'\]"):
        env.step(actions(env, uav_9=0))
    still_usable(env)


def test_an_action_out_of_range_names_the_agent_and_its_action_set(env):
    with pytest.raises(ValueError, match=r"the action 800 of uav_2 is outside its action set 0\.\.799"):
        env.step(actions(env, uav_2=800))
    with pytest.raises(ValueError, match=r"the action 25 of uav_0 is outside its action set 0\.\.24"):
        env.step(actions(env, uav_0=25))
    with pytest.raises(ValueError, match=r"the action -1 of uav_1"):
        env.step(actions(env, uav_1=-1))
    still_usable(env)


def test_a_wrong_dtype_is_refused_by_type(env):
    with pytest.raises(TypeError, match="the action of uav_1 must be an integer in 0..799, not the float 3.5"):
        env.step(actions(env, uav_1=3.5))
    with pytest.raises(TypeError, match="not the str '3'"):
        env.step(actions(env, uav_1="3"))
    with pytest.raises(TypeError, match="not the bool True"):
        env.step(actions(env, uav_1=True))
    with pytest.raises(TypeError, match="not the float32"):
        env.step(actions(env, uav_1=np.float32(2)))
    with pytest.raises(TypeError, match="actions must be a dict"):
        env.step([0, 0, 0, 0, 0])
    still_usable(env)


def test_numpy_integers_are_actions(env):
    env.step(actions(env, uav_0=np.int64(3), uav_1=np.array(7, dtype=np.uint16)))


def test_a_wrong_shape_is_named(env):
    with pytest.raises(ValueError, match=r"the action of uav_4 has shape \(2,\)"):
        env.step(actions(env, uav_4=np.array([1, 2])))
    still_usable(env)


def test_step_after_the_episode_ended_says_to_reset(small):
    env = armarl.parallel_env(small, seed=1)
    env.reset(seed=1)
    while env.agents:
        env.step(actions(env))
    with pytest.raises(RuntimeError, match=r"the episode is over .*call reset\(\)"):
        env.step(actions(env))
    obs, _ = env.reset()
    assert set(obs) == set(env.possible_agents)


def test_step_before_reset_says_to_reset():
    env = armarl.parallel_env()
    with pytest.raises(RuntimeError, match=r"call reset\(\)"):
        env.step(actions(env))
    with pytest.raises(RuntimeError, match=r"call reset\(\)"):
        env.state()


def test_a_bad_config_key_or_value_is_named():
    with pytest.raises(armarl.ConfigError, match="fas.portz"):
        armarl.parallel_env({"fas": {"portz": 4}})
    with pytest.raises(armarl.ConfigError, match=r"fas.ports = 0 is out of range"):
        armarl.parallel_env({"fas": {"ports": 0}})
    with pytest.raises(armarl.ConfigError, match=r"learning.lr = NaN is out of range"):
        armarl.parallel_env({"learning": {"lr": math.nan}})
    with pytest.raises(armarl.ConfigError, match=r"config key `fas.ports`"):
        armarl.parallel_env({"fas": {"ports": "many"}})
    with pytest.raises(armarl.ConfigError, match=r"config key `geometry.bs\[1\]`: a object cannot"):
        armarl.parallel_env({"geometry": {"bs": [0.0, object(), 0.0]}})
    with pytest.raises(armarl.ConfigError, match="unknown preset"):
        armarl.parallel_env({"preset": "fast"})
    # A ConfigError is a ValueError.
    with pytest.raises(ValueError):
        armarl.parallel_env({"epochs": {"count": -1}})


def test_a_config_file_that_is_not_there_is_named(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(armarl.ConfigError, match="nope.toml"):
        armarl.parallel_env(str(missing))
    bad = tmp_path / "bad.toml"
    bad.write_text("[fas]\nports = 0\n")
    with pytest.raises(armarl.ConfigError, match="fas.ports"):
        armarl.parallel_env(bad)
    with pytest.raises(TypeError, match="config must be None, a path to a TOML file or a dict"):
        armarl.parallel_env(3.5)


def test_bad_seeds_and_options_are_named():
    with pytest.raises(ValueError, match="seed -1 is not a whole number"):
        armarl.parallel_env(seed=-1)
    env = armarl.parallel_env()
    with pytest.raises(ValueError, match="seed 1.5 is not"):
        env.reset(seed=1.5)
    with pytest.raises(ValueError, match=r"options\['stream'\] = 'test' is not one of"):
        env.reset(options={"stream": "test", "episode": 0})
    with pytest.raises(ValueError, match=r"options\['episode'\] = -2"):
        env.reset(options={"stream": "final", "episode": -2})
    with pytest.raises(ValueError, match=r"needs options\['episode'\]"):
        env.reset(options={"stream": "final"})
    with pytest.warns(UserWarning, match=r"reset ignores the options \['episodes'\]"):
        env.reset(options={"episodes": 3})
    with pytest.raises(ValueError, match="unknown agent 'uav_5'"):
        env.action_space("uav_5")


def test_a_policy_that_is_not_a_run_is_named(tmp_path):
    with pytest.raises(ValueError, match="is not a run folder: it has no config.toml"):
        armarl.policy_from_run(tmp_path)
    with pytest.raises(ValueError, match='unknown reference policy "best"; the references are random, straight'):
        armarl.reference_policy("best", armarl.parallel_env())
    with pytest.raises(RuntimeError, match="bound to no env"):
        armarl.reference_policy("straight")({})
