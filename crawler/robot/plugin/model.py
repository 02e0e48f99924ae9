"""Scenes whose MJCF carries the lattice law for the "crawler.lattice" engine plugin.

`plugin_xml(scene)` is the scene's MJCF plus

    <extension><plugin plugin="crawler.lattice"><instance name="lattice">
        <config key="numeric" value="crawler_lattice"/></instance></plugin></extension>
    <custom><numeric name="crawler_lattice" data="..."/></custom>

where the numeric packs the law (a fitted bspline3 `ForceLaw`'s spline, domain and outside
extension), the scene's shear tilt and its coupling (crawler.robot.coupling) in the layout
`lattice_plugin.c` documents, written with 17 significant digits (exact round trip). Each
model thus carries its own law: any MuJoCo host that has loaded the plugin
(crawler.robot.plugin.build) applies the lattice, with no mjcb_passive installed.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from crawler.robot.coupling import LatticeCoupling
from crawler.robot.law import LatticeLaw
from crawler.robot.mjcf import ROBOT_FILE
from crawler.robot.plugin.build import PLUGIN_NAME, load
from crawler.robot.scene import CrawlerScene, base_law, shear_tilt
from fe_surrogate.law.force_law import ForceLaw

LAYOUT_VERSION = 1  # lattice_plugin.c LAYOUT_VERSION
NUMERIC = "crawler_lattice"  # default numeric name (lattice_plugin.c DEFAULT_NUMERIC)
INSTANCE = "lattice"


def fitted_law(law: LatticeLaw) -> ForceLaw:
    """The bspline3 `ForceLaw` behind a fitted `LatticeLaw` (its shear tilt removed).

    Raises:
        ValueError: `law` is not a fitted law (e.g. a TEST fixture), which the plugin cannot carry.
    """
    source = getattr(base_law(law).evaluate, "__self__", None)
    if not isinstance(source, ForceLaw):
        raise ValueError(f"law: the crawler.lattice plugin carries fitted force laws only, not {law.name!r}")
    return source


def law_vector(law: ForceLaw, coupling: LatticeCoupling, tilt: float) -> np.ndarray:
    """The packed numeric of `lattice_plugin.c` for `law` tilted by -tilt gamma, coupled by `coupling`."""
    data = law.kernel_data()
    header = np.concatenate([
        [LAYOUT_VERSION, coupling.jacobian.shape[1]],
        data.coefficients.shape, data.occupancy.shape,
        data.origin, data.inv_spacing, data.n_intervals, data.lo, data.hi, data.outside_stiffness, data.saturation,
        [coupling.energy_scale], coupling.offset, coupling.damping, coupling.modal_mass, coupling.scales,
        [coupling.loss_factor, tilt],
    ]).astype(float)
    parts = (header, coupling.jacobian.ravel(), data.coefficients.ravel(), data.occupancy.ravel().astype(float))
    return np.concatenate(parts)


def with_plugin(xml: str, vector: np.ndarray, numeric: str = NUMERIC) -> str:
    """`xml` (an MJCF model) with a crawler.lattice instance reading the numeric `numeric` = `vector`."""
    root = ET.fromstring(xml)
    if root.find(f"custom/numeric[@name='{numeric}']") is not None:
        raise ValueError(f"xml: already has a custom numeric {numeric!r}")
    extension = root.find("extension")
    if extension is None:
        extension = ET.SubElement(root, "extension")
    instance = ET.SubElement(ET.SubElement(extension, "plugin", plugin=PLUGIN_NAME), "instance", name=INSTANCE)
    ET.SubElement(instance, "config", key="numeric", value=numeric)
    custom = root.find("custom")
    if custom is None:
        custom = ET.SubElement(root, "custom")
    data = " ".join(repr(float(v)) for v in vector)  # shortest exact round trip
    ET.SubElement(custom, "numeric", name=numeric, size=str(len(vector)), data=data)
    return ET.tostring(root, encoding="unicode")


def plugin_xml(scene: CrawlerScene) -> str:
    """The MJCF of `scene` with the lattice as a plugin instance (its assets: `scene.assets`).

    Raises:
        ValueError: the scene's law is not a fitted law.
    """
    vector = law_vector(fitted_law(scene.law), scene.coupling, shear_tilt(scene.law))
    return with_plugin(scene.xml, vector)


def plugin_model(scene: CrawlerScene) -> mujoco.MjModel:
    """`scene`'s model with the lattice as a plugin (loads the plugin; see `plugin_xml`).

    Raises:
        crawler.robot.plugin.build.PluginBuildError: the plugin cannot be built.
    """
    load()
    return mujoco.MjModel.from_xml_string(plugin_xml(scene), scene.assets)


def write_scene(scene: CrawlerScene, directory: str | Path) -> Path:
    """Write the plugin scene (`scene.xml` and the robot file it includes) into `directory`.

    Returns the scene file's path, e.g. for ``python -m mujoco.viewer --mjcf=PATH``.
    """
    if ROBOT_FILE not in scene.assets:
        raise ValueError(f"scene: its assets miss the robot file {ROBOT_FILE!r}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for name, content in scene.assets.items():
        (directory / name).write_bytes(content)
    path = directory / "scene.xml"
    path.write_text(plugin_xml(scene))
    return path
