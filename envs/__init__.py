"""Gymnasium environments of the crawler robot.

Importing `envs` registers `Crawler-v0` (envs.crawler_v0.CrawlerEnv, the local gait: central
bellow and pads) and `CrawlerGlobal-v0` (the same env with gait="global": compression servo and
pads, on the baseline law from eps = 0.03, `GLOBAL_ENV_KWARGS`), so both `gymnasium.make("Crawler-v0")` after `import envs` and
`gymnasium.make("envs:Crawler-v0")` work. The env module (MuJoCo, numba) is
imported only when an env is made. Reference: docs/environment.md.
"""

from gymnasium.envs.registration import register, registry

ENV_ID = "Crawler-v0"
GLOBAL_ENV_ID = "CrawlerGlobal-v0"
MAX_EPISODE_STEPS = 3000  # 60 s at the default dt = 10 x 2 ms

#: CrawlerGlobal-v0's defaults: the baseline (not nudged) lattice, which global switching is made
#: for, starting unbuckled at eps = 0.03 (the report's global gait runs 0.03 -> 0.0845).
GLOBAL_ENV_KWARGS = {"gait": "global", "law": "baseline", "compression": 0.03}

for _id, _kwargs in ((ENV_ID, {}), (GLOBAL_ENV_ID, GLOBAL_ENV_KWARGS)):
    if _id not in registry:
        register(id=_id, entry_point="envs.crawler_v0:CrawlerEnv", max_episode_steps=MAX_EPISODE_STEPS, kwargs=_kwargs)
