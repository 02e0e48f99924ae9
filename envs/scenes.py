"""One compiled scene per (scene options, force law), shared by the envs that use them.

Building a `crawler.robot.scene.CrawlerScene` compiles the MJCF and settles the
pads (about 0.1 s; the first scene of a law also compiles its callback).
Envs with equal `SceneParams` and the same law (kernel) share the scene, hence one
MjModel registered once with the law's callback, each with its own MjData.
The cache holds scenes weakly: a scene no env uses is freed (and unregistered
from its callback, crawler.robot.scene).
"""

from __future__ import annotations

import weakref

from crawler.robot.law import LatticeLaw
from crawler.robot.params import SceneParams
from crawler.robot.scene import CrawlerScene

from envs import lease

_SCENES: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def shared_scene(params: SceneParams, law: LatticeLaw, xml: str | None = None) -> CrawlerScene:
    """The scene of `params` driven by `law` (compiled from `xml` instead of the generated MJCF
    if given: CrawlerEnv's `xml_file`), built on first use.

    Do not modify the returned scene's model: other envs may share it.
    """
    key = (params, law.kernel, xml)  # one kernel, one law: e.g. repeated AnalyticTestLaw().lattice_law()
    scene = _SCENES.get(key)
    if scene is None:
        with lease.suspended():  # scenes are built with no passive callback installed
            scene = CrawlerScene(params, law, xml)
        _SCENES[key] = scene
    return scene
