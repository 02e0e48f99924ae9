"""Reinforcement learning: train a stable-baselines3 PPO agent on Crawler-v0 and compare it with the
random policy; the learning curve is saved as a figure. Needs the `rl` extra:

    pip install torch==2.13.0 && pip install -e '.[rl]'
    python examples/05_ppo.py                 # ~2 min on 2 cores

The agent sees the named observation without the absolute positions and acts in [-1, 1]
(RescaleAction). Episodes are 5 s (250 steps); the analytic TEST law keeps the physics cheap.
"""

import time

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np
import torch
from gymnasium.wrappers import RescaleAction, TimeLimit
from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor

import envs  # registers Crawler-v0
from crawler.robot.testing import AnalyticTestLaw
from _common import output_folder

EPISODE_STEPS = 250
TRAIN_STEPS = 15_000


def make_env() -> gym.Env:
    env = gym.make("Crawler-v0", law=AnalyticTestLaw(), exclude_current_positions_from_observation=True,
                   max_episode_steps=EPISODE_STEPS)
    return RescaleAction(env, -1.0, 1.0)


def mean_return(policy, episodes: int = 3, seed: int = 100) -> float:
    """Mean undiscounted return of `policy(observation) -> action` over seeded episodes."""
    env, returns = make_env(), []
    for k in range(episodes):
        observation, _ = env.reset(seed=seed + k)
        done, total = False, 0.0
        while not done:
            observation, reward, terminated, truncated, _ = env.step(policy(observation))
            total += reward
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns))


out, _ = output_folder("05_ppo", __doc__)
torch.set_num_threads(1)  # a 64 x 64 MLP: more threads only add overhead
start = time.perf_counter()
train_env = Monitor(make_env())
cpu = time.process_time()
torch.manual_seed(0)
model = PPO("MlpPolicy", train_env, n_steps=EPISODE_STEPS, batch_size=EPISODE_STEPS, n_epochs=5, learning_rate=1e-3,
            seed=0, verbose=0)
model.learn(total_timesteps=TRAIN_STEPS)
print(f"trained {TRAIN_STEPS} steps in {time.perf_counter() - start:.0f} s ({time.process_time() - cpu:.0f} s of CPU)")

rng = np.random.default_rng(0)
random_return = mean_return(lambda obs: rng.uniform(-1.0, 1.0, 3).astype(np.float32))
ppo_return = mean_return(lambda obs: model.predict(obs, deterministic=True)[0])  # the policy's mean action
sampled_return = mean_return(lambda obs: model.predict(obs, deterministic=False)[0])  # as it explored in training
print(f"mean return over 3 episodes of {EPISODE_STEPS} steps: PPO {ppo_return:.2f} (sampling its actions "
      f"{sampled_return:.2f}), random {random_return:.2f}")

returns = np.array(train_env.get_episode_rewards())
steps = np.cumsum(train_env.get_episode_lengths())
fig, ax = plt.subplots(figsize=(5.5, 3.5), layout="constrained")
ax.plot(steps, returns, ".", alpha=0.4, label="training episodes")
if len(returns) >= 5:
    ax.plot(steps[4:], np.convolve(returns, np.ones(5) / 5, "valid"), label="mean of 5")
ax.axhline(random_return, color="0.4", ls="--", label="random policy")
ax.axhline(ppo_return, color="C3", label="trained (deterministic)")
ax.set_xlabel("environment steps")
ax.set_ylabel("episode return")
ax.legend(frameon=False)
fig.savefig(out / "learning_curve.png", dpi=120)
print(f"wrote {out / 'learning_curve.png'}")
if not ppo_return > random_return:
    raise SystemExit(f"PPO ({ppo_return:.2f}) did not beat the random policy ({random_return:.2f})")
