"""Scenes whose MJCF carries the lattice law for the "crawler.lattice" engine plugin.

`plugin_xml(scene)` is the scene's MJCF plus

    <extension><plugin plugin="crawler.lattice"><instance name="lattice">
        <config key="numeric" value="crawler_lattice"/></instance></plugin></extension>
    <custom><numeric name="crawler_lattice" data="..."/></custom>

where the numeric packs the law (a fitted bspline3 `ForceLaw`'s spline, domain and outside
extension), the scene's shear tilt, its CONSTANTS row (coupling, masses, damping, dof roles,
actuator transmissions: crawler.robot.callback.model_constants) and the ledger's field offsets
(crawler.robot.ledger) in the layout `lattice_plugin.c` documents, each value written as the
shortest decimal that reads back to the same double. Each model thus carries its own law: any
MuJoCo host that has loaded the plugin (crawler.robot.plugin.build) applies the lattice and books
the energy ledger into mjData.userdata, with no mjcb_passive installed.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from crawler.robot import ledger
from crawler.robot.callback import model_constants
from crawler.robot.law import LatticeLaw
from crawler.robot.mjcf import ROBOT_FILE
from crawler.robot.plugin.build import PLUGIN_NAME, load
from crawler.robot.scene import CrawlerScene, base_law, shear_tilt
from fe_surrogate.law.force_law import ForceLaw

LAYOUT_VERSION = 3  # lattice_plugin.c LAYOUT_VERSION
NUMERIC = "crawler_lattice"  # default numeric name (lattice_plugin.c DEFAULT_NUMERIC)
INSTANCE = "lattice"
# lattice_plugin.c enum Constant and enum Userdata, in order: the fields whose offsets the numeric carries
CONSTANT_FIELDS = ("nv", "nu", "timestep", "energy_scale", "offset", "jacobian", "damping", "modal_mass", "scales",
                   "loss_factor", "mass", "dof_damping", "dof_role", "actuator_dof", "actuator_gear")
USERDATA_FIELDS = ("status", "book_only", "time_prev", "stage", "outside_now", "elastic_energy", "kinetic_energy",
                   "elastic_energy_start", "kinetic_energy_start", *ledger.ACCUMULATORS, "actuator_work_positive",
                   "actuator_work_net", "qvel_start", "qvel_prev", "force_elastic_prev", "force_damping_prev")
_STEP_ROWS = (ledger.STEP_ELASTIC, ledger.STEP_LATTICE_DAMPING, ledger.STEP_JOINT_DAMPING, ledger.STEP_CONSTRAINT,
              ledger.STEP_BIAS, ledger.STEP_ACTUATOR)


def fitted_law(law: LatticeLaw) -> ForceLaw:
    """The bspline3 `ForceLaw` behind a fitted `LatticeLaw` (its shear tilt removed).

    Raises:
        ValueError: `law` is not a fitted law (e.g. a TEST fixture), which the plugin cannot carry.
    """
    source = getattr(base_law(law).evaluate, "__self__", None)
    if not isinstance(source, ForceLaw):
        raise ValueError(f"law: the crawler.lattice plugin carries fitted force laws only, not {law.name!r}")
    return source


def _offsets() -> np.ndarray:
    """The CONSTANTS and USERDATA offsets (crawler.robot.ledger) in the plugin's field order."""
    step = ledger.USERDATA["step_force"]
    userdata = [ledger.USERDATA[name] for name in USERDATA_FIELDS]
    stop = step + ledger.STEP_ROWS * ledger.NV_MAX
    userdata += [step + row * ledger.NV_MAX for row in _STEP_ROWS] + [step, stop, *ledger.ACCUMULATOR_SLICE]
    return np.array([ledger.CONSTANTS[name] for name in CONSTANT_FIELDS] + userdata, dtype=float)


def law_vector(law: ForceLaw, constants: np.ndarray, tilt: float) -> np.ndarray:
    """The packed numeric of `lattice_plugin.c`: `law` tilted by -tilt gamma, for a model whose
    CONSTANTS row (crawler.robot.callback.model_constants) is `constants`."""
    data = law.kernel_data()
    nv, nu = constants[ledger.CONSTANTS["nv"]], constants[ledger.CONSTANTS["nu"]]
    header = np.concatenate([
        [LAYOUT_VERSION, nv, nu], data.coefficients.shape, data.occupancy.shape,
        data.origin, data.inv_spacing, data.n_intervals, data.lo, data.hi, data.outside_stiffness, data.saturation,
        [tilt, ledger.USERDATA_SIZE, ledger.CONSTANTS_SIZE, ledger.NV_MAX, ledger.ROLE_TANGENTIAL, ledger.ROLE_NORMAL],
        ledger.RK4_WEIGHTS,
        [len(CONSTANT_FIELDS), len(USERDATA_FIELDS) + len(_STEP_ROWS) + 4],
    ]).astype(float)
    parts = (header, _offsets(), constants, data.coefficients.ravel(), data.occupancy.ravel().astype(float))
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
    constants = model_constants(scene.model, scene.coupling)
    vector = law_vector(fitted_law(scene.law), constants, shear_tilt(scene.law))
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
