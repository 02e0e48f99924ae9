"""Gymnasium environments of the crawler robot.

Importing `envs` registers `Crawler-v0` (envs.crawler_v0.CrawlerEnv), so both
`gymnasium.make("Crawler-v0")` after `import envs` and
`gymnasium.make("envs:Crawler-v0")` work. The env module (MuJoCo, numba) is
imported only when an env is made.
"""

from gymnasium.envs.registration import register, registry

ENV_ID = "Crawler-v0"
MAX_EPISODE_STEPS = 3000  # 60 s at the default dt = 20 x 1 ms

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="envs.crawler_v0:CrawlerEnv", max_episode_steps=MAX_EPISODE_STEPS)
