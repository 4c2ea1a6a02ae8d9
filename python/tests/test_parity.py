"""The package plays and scores exactly as the cluster does: the reference policies and a
trained run's greedy agents, played through the Python env and scored by
``armarl.evaluate``, give that run's ``references.csv`` and ``final_eval.csv`` to the last
digit."""

import csv

import pytest

import armarl

FIELDS = [
    "mean_error_m",
    "mse_m2",
    "error_median_m",
    "error_p95_m",
    "error_p99_m",
    "deadline_miss_rate",
    "score",
]


def rows(run):
    with open(run / "references.csv") as f:
        return {r["policy"]: r for r in csv.DictReader(f)}


@pytest.mark.parametrize(
    "name", ["straight", "heuristic", "heuristic_level", "random", "oracle_independent", "oracle"]
)
def test_a_reference_policy_through_the_env_equals_its_row_of_references_csv(trained_run, name):
    e = armarl.evaluate(armarl.reference_policy(name), config=trained_run / "config.toml")
    row = rows(trained_run)[name]
    for f in FIELDS:
        assert getattr(e, f) == float(row[f]), f
    assert e.episodes == 5 and e.slots == 50


def test_a_trained_run_s_agents_through_the_env_equal_its_final_eval_and_references(trained_run):
    policy = armarl.policy_from_run(trained_run)
    assert policy.epoch == 1
    e = armarl.evaluate(policy, name="ar (this run)")
    assert e.final_eval_csv == (trained_run / "final_eval.csv").read_text()
    assert e.references_csv == (trained_run / "references.csv").read_text()


def test_a_trained_run_s_agents_differ_from_an_untrained_start(trained_run):
    first = armarl.evaluate(armarl.policy_from_run(trained_run, epoch=0), name="epoch 0")
    last = armarl.evaluate(armarl.policy_from_run(trained_run), name="epoch 1")
    assert first.final_eval_csv != last.final_eval_csv


def test_a_plain_callable_is_a_policy(small):
    def always_zero(obs):
        return {a: 0 for a in obs}

    e = armarl.evaluate(always_zero, config=small)
    assert e.name == "always_zero"
    assert list(e.references)[0] == "always_zero"
    assert e.episodes == 5
    assert e.references["straight"]["score"] == 0.0
    assert e.references["oracle"]["score"] == 1.0
    assert "always_zero" in str(e)


def test_the_eval_stream_is_scored_beside_the_references_on_the_same_episodes(small):
    e = armarl.evaluate(armarl.reference_policy("heuristic"), config=small, stream="eval")
    assert e.episodes == 3  # epochs.eval_episodes of the small config
    # Played through the Python env, the heuristic equals its row played in Rust alone.
    assert e.mse_m2 == e.references["heuristic"]["mse_m2"]
    final = armarl.evaluate(armarl.reference_policy("heuristic"), config=small)
    assert final.mse_m2 != e.mse_m2


def test_episodes_played_in_one_s_own_loop_are_scored_as_evaluate_scores_them(small):
    env = armarl.parallel_env(small)
    policy = armarl.reference_policy("straight", env)
    tally = armarl.Tally()
    for i in range(5):
        obs, _ = env.reset(options={"stream": "final", "episode": i})
        while env.agents:
            obs, *_ = env.step(policy(obs))
        assert env.state()[-1] == 1.0  # the state the episode ended in
        tally.add(env.last_episode())
    mine = armarl.score(tally, small, name="straight, my loop")
    theirs = armarl.evaluate(armarl.reference_policy("straight"), config=small)
    assert mine.mse_m2 == theirs.mse_m2 == mine.references["straight"]["mse_m2"]
    assert mine.score == 0.0
    with pytest.raises(ValueError, match="the tally holds 5 episodes; the eval stream of this config has 3"):
        armarl.score(tally, small, stream="eval")
