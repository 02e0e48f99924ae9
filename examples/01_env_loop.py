"""The environment loop: check the env with gymnasium's checker, then step it with random actions
and read the physical quantities from `info`.

    python examples/01_env_loop.py            # ~1 min (the force law's kernel compiles once)
"""

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import envs  # registers Crawler-v0 and CrawlerGlobal-v0
from _common import output_folder

out, _ = output_folder("01_env_loop", __doc__)
env = gym.make("Crawler-v0")  # local gait, the shipped robot law, headless (render_mode=None)
check_env(env.unwrapped)  # passes without a display: no window is ever opened
print("check_env passed")
print("observation:", ", ".join(env.unwrapped.obs_names))

observation, info = env.reset(seed=0)
env.action_space.seed(0)
total = 0.0
for step in range(250):  # 5 s of simulated time (dt = 20 ms)
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
    total += reward
    if terminated or truncated:
        break
named = dict(zip(env.unwrapped.obs_names, observation))
print(f"after {step + 1} steps: return {total:.3f}, mode {info['lattice_mode'].name}, "
      f"distance {1e3 * info['distance_travelled']:.3f} mm, energy used {1e3 * info['energy_used']:.3f} mJ, "
      f"shear gamma {named['gamma']:.4f}, hole opening delta_bar {named['delta_bar']:.4f}")
terms = ("reward_forward", "reward_drive_energy", "reward_pad_energy")
assert reward == sum(info[t] for t in terms)  # the reward terms sum exactly to the reward
(out / "last_info.txt").write_text("\n".join(f"{k}: {info[k]}" for k in (*terms, "distance_travelled", "energy_used")) + "\n")
env.close()
