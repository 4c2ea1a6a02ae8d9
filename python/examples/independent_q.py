"""A first learner on armarl's world, in the style of PettingZoo's tutorials: one linear
Q-function per agent, trained by Q-learning with ε-greedy exploration on the team
reward, then scored by `armarl.evaluate` beside the reference policies.

    python python/examples/independent_q.py [--episodes 300] [--seed 1] [--config FILE]

It needs only the package (`pip install ./python`) and numpy. It is a starting point,
not a peer of AR-MARL: a linear Q over 800 joint movement-and-port actions learns slowly.
"""

import argparse

import numpy as np

import armarl


class LinearQ:
    """Q(o, a) = W[a] · [o, 1], learned by one-step Q-learning."""

    def __init__(self, obs_len, actions, rng, lr=0.01, gamma=0.9):
        self.w = np.zeros((actions, obs_len + 1))
        self.rng, self.lr, self.gamma = rng, lr, gamma

    def features(self, obs):
        return np.append(obs.astype(np.float64), 1.0)

    def act(self, obs, epsilon):
        if self.rng.random() < epsilon:
            return int(self.rng.integers(len(self.w)))
        return int(np.argmax(self.w @ self.features(obs)))

    def learn(self, obs, action, reward, next_obs, terminal):
        x = self.features(obs)
        target = reward if terminal else reward + self.gamma * np.max(self.w @ self.features(next_obs))
        self.w[action] += self.lr * (target - self.w[action] @ x) * x


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=300)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--config", default=None)
    a = p.parse_args()

    env = armarl.parallel_env(a.config, seed=a.seed)
    rng = np.random.default_rng(a.seed)
    learners = {
        agent: LinearQ(env.observation_space(agent).shape[0], env.action_space(agent).n, rng)
        for agent in env.possible_agents
    }
    observations, _ = env.reset(seed=a.seed)
    for episode in range(a.episodes):
        if episode:
            observations, _ = env.reset()
        epsilon = max(0.05, 1.0 - episode / (0.8 * a.episodes))
        errors = []
        while env.agents:
            actions = {agent: learners[agent].act(observations[agent], epsilon) for agent in env.agents}
            next_obs, rewards, terminations, _, infos = env.step(actions)
            for agent, q in learners.items():
                q.learn(observations[agent], actions[agent], rewards[agent], next_obs[agent], terminations[agent])
            observations = next_obs
            errors.append(infos["uav_0"]["error_m"])
        if (episode + 1) % max(1, a.episodes // 10) == 0:
            print(f"episode {episode + 1}/{a.episodes}: mean error {np.mean(errors):.3f} m, ε {epsilon:.2f}")

    def greedy(obs):
        return {agent: learners[agent].act(obs[agent], 0.0) for agent in obs}

    result = armarl.evaluate(greedy, config=a.config, seed=a.seed, name="independent linear Q")
    print(result)
    print(f"score: {result.score:.3f} (0 = straight flight, 1 = the oracle)")


if __name__ == "__main__":
    main()
