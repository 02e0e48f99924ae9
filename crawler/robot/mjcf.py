"""MJCF of the crawler, built procedurally from one base model.

The base model is `assets/crawler_robot.xml` (the robot) included by
`assets/crawler_scene.xml` (worktop, options, contact pairs), as in
dm_control's `suite/swimmer.py::_make_model`: the templates fix the
structure and the default classes by role (glide, pad, bellow, compression,
visual, collision); this module writes every number from `crawler.robot.params`
and removes what the scene's gait does not use. Units: SI (the `crawler` package docstring).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from fe_surrogate.law.force_law import ASSETS_DIR as ASSETS
from crawler.robot.params import STANDARD_GRAVITY, RobotParams, SceneParams

ROBOT_FILE = "crawler_robot.xml"
SCENE_FILE = "crawler_scene.xml"
HOME_KEY = "home"
# solimp width (m), midpoint and power of the transition from dmin to dmax: no effect, as dmin = dmax
# (SceneParams.contact_impedance)
_SOLIMP_SHAPE = (0.001, 0.5, 2.0)


@dataclass(frozen=True)
class HomePose:
    """Lattice state of the home keyframe at the scene's compression.

    Attributes:
        gamma: shear u_s/H of the rest state (dimensionless).
        delta_bar: hole opening delta/(2r) of the rest state (dimensionless).
        pad_top, pad_bottom: slide positions of the pressed pads (m, negative:
            the contact's static penetration; found by settling, crawler.robot.scene).
    At home both pads are pressed, the central bellow is off (a displacement-controlled one
    holds the rest opening) and everything is at rest.
    """

    gamma: float
    delta_bar: float
    pad_top: float = 0.0
    pad_bottom: float = 0.0


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.12g}" for v in values)


def _one(root: ET.Element, path: str) -> ET.Element:
    found = root.findall(path)
    if len(found) != 1:
        raise ValueError(f"MJCF template: expected one element at {path!r}, found {len(found)}")
    return found[0]


def _set_inertial(body: ET.Element, mass: float, half_size: tuple[float, float, float]) -> None:
    """Mass (kg) and the inertia (kg m^2) of a uniform box of the given half sizes (m)."""
    a, b, c = (2.0 * h for h in half_size)
    inertia = (mass * (b * b + c * c) / 12.0, mass * (a * a + c * c) / 12.0, mass * (a * a + b * b) / 12.0)
    inertial = _one(body, "inertial")
    inertial.set("mass", _fmt(mass))
    inertial.set("diaginertia", _fmt(*inertia))


def _fixture_height(robot: RobotParams) -> float:
    """z (m) of the fixture centres: pad thickness + stroke clearance + half the lattice depth."""
    return robot.pad.thickness + robot.pad.stroke + 0.5 * robot.lattice.depth


def robot_mjcf(robot: RobotParams, gait: str) -> str:
    """The robot's MJCF for one gait ("local" or "global")."""
    root = ET.parse(ASSETS / ROBOT_FILE).getroot()
    lattice, pad, bellow, drive = robot.lattice, robot.pad, robot.bellow, robot.compression_drive

    _one(root, ".//default[@class='glide']/joint").set("damping", _fmt(robot.glide_damping))
    # F = k (stroke (1 - 2 p) - z) - c dz/dt = gain p + bias0 + bias1 z + bias2 dz/dt
    pad_bellow = _one(root, ".//default[@class='pad']/general")
    pad_bellow.set("dynprm", _fmt(pad.time_constant))
    pad_bellow.set("gainprm", _fmt(-2.0 * pad.stiffness * pad.stroke))
    pad_bellow.set("biasprm", _fmt(pad.stiffness * pad.stroke, -pad.stiffness, -pad.damping))
    pad_bellow.set("forcerange", _fmt(-pad.press_force, pad.lift_force))
    central = _one(root, ".//default[@class='bellow']/general")
    central.set("dynprm", _fmt(bellow.time_constant))
    central.set("forcerange", _fmt(-bellow.close_force, bellow.open_force))
    if bellow.control == "force":
        central.set("ctrlrange", _fmt(-bellow.close_force, bellow.open_force))
    else:  # position servo on the filtered target p (m): F = k p - k delta - c d delta/dt
        central.set("ctrlrange", _fmt(-2.0 * lattice.hole_radius, 2.0 * lattice.hole_radius))
        central.set("gainprm", _fmt(bellow.stiffness))
        central.set("biastype", "affine")
        central.set("biasprm", _fmt(0.0, -bellow.stiffness, -bellow.damping))
    compress = _one(root, ".//default[@class='compression']")
    _one(compress, "position").set("kp", _fmt(drive.stiffness))
    _one(compress, "position").set("timeconst", _fmt(drive.command_time_constant))
    _one(compress, "joint").set("damping", _fmt(drive.damping))

    z = _fixture_height(robot)
    height = lattice.compressed_height
    half_fixture = (0.5 * lattice.length, 0.5 * robot.fixture_width, 0.5 * lattice.depth)
    half_pad = (0.5 * pad.length, 0.5 * pad.width, 0.5 * pad.thickness)
    pad_offset = -(0.5 * lattice.depth + pad.stroke + 0.5 * pad.thickness)
    bottom = _one(root, ".//body[@name='bottom']")
    carriage = _one(root, ".//body[@name='carriage_top']")
    top = _one(carriage, "body[@name='top']")
    bottom.set("pos", _fmt(0.0, -0.5 * robot.fixture_width, z))
    carriage.set("pos", _fmt(0.0, height + 0.5 * robot.fixture_width, z))
    _set_inertial(bottom, robot.fixture_body_mass, half_fixture)
    _set_inertial(carriage, robot.carriage_mass, half_fixture)
    top_mass = robot.top_body_mass + (drive.rail_mass if gait == "global" else 0.0)
    _set_inertial(top, top_mass, half_fixture)
    for body, side in ((bottom, "bottom"), (top, "top")):
        _one(body, f"geom[@name='fixture_{side}']").set("size", _fmt(*half_fixture))
    for body, side in ((bottom, "bottom"), (carriage, "top")):
        pad_body = _one(body, f"body[@name='pad_{side}']")
        pad_body.set("pos", _fmt(0.0, 0.0, pad_offset))
        _set_inertial(pad_body, pad.mass, half_pad)
        for geom in pad_body.findall("geom"):
            geom.set("size", _fmt(*half_pad))
    hole = _one(root, ".//body[@name='hole']")
    hole.set("pos", _fmt(0.0, 0.5 * height, z))
    _set_inertial(hole, lattice.delta_mass, (lattice.hole_radius,) * 3)
    eps0 = lattice.compression
    _one(root, ".//actuator/position[@name='compress']").set(
        "ctrlrange", _fmt((drive.min_compression - eps0) * lattice.length, (drive.max_compression - eps0) * lattice.length)
    )

    actuators = _one(root, "actuator")
    if gait == "local":  # the top fixture welded to its carriage
        top.remove(_one(top, "joint[@name='compress']"))
        actuators.remove(_one(actuators, "position[@name='compress']"))
    elif gait == "global":
        actuators.remove(_one(actuators, "general[@name='bellow']"))
    else:
        raise ValueError(f"unknown gait {gait!r}")
    return ET.tostring(root, encoding="unicode")


def _home_key(robot_root: ET.Element, robot: RobotParams, home: HomePose) -> ET.Element:
    """The home keyframe, with qpos, ctrl and act in MuJoCo's compiled order.

    Joints compile in depth-first document order and actuators in document
    order; activations exist for the filter actuators (classes pad, bellow,
    compression); the compression target starts at 0 (the scene's compression).
    """
    lattice = robot.lattice
    qpos_by_joint = {
        "glide_top": home.gamma * lattice.length,
        "delta": home.delta_bar * 2.0 * lattice.hole_radius,
        "pad_top": home.pad_top,
        "pad_bottom": home.pad_bottom,
    }
    joints = [j.get("name") for j in _one(robot_root, "worldbody").iter("joint")]
    actuators = list(_one(robot_root, "actuator"))
    ctrl_by_actuator = {"pad_top": 1.0, "pad_bottom": 1.0}
    if robot.bellow.control == "displacement":  # the servo holds the rest opening
        ctrl_by_actuator["bellow"] = qpos_by_joint["delta"]
    qpos = [qpos_by_joint.get(name, 0.0) for name in joints]
    ctrl = [ctrl_by_actuator.get(a.get("name"), 0.0) for a in actuators]
    act = [ctrl_by_actuator.get(a.get("name"), 0.0) for a in actuators if a.get("class") in ("pad", "bellow", "compression")]
    key = ET.Element("key", name=HOME_KEY)
    key.set("qpos", _fmt(*qpos))
    key.set("qvel", _fmt(*([0.0] * len(joints))))
    key.set("ctrl", _fmt(*ctrl))
    key.set("act", _fmt(*act))
    return key


def scene_mjcf(params: SceneParams, home: HomePose, nuserdata: int) -> tuple[str, dict[str, bytes]]:
    """The scene's MJCF and the assets it includes, for `MjModel.from_xml_string`.

    Args:
        params: the scene.
        home: lattice rest state written into the home keyframe.
        nuserdata: size of mjData.userdata (the in-step energy ledger).
    Returns:
        (scene XML, {robot file name: robot XML bytes}).
    """
    robot_xml = robot_mjcf(params.robot, params.gait)
    root = ET.parse(ASSETS / SCENE_FILE).getroot()
    option = _one(root, "option")
    option.set("timestep", _fmt(params.timestep))
    option.set("integrator", params.integrator)
    option.set("gravity", _fmt(0.0, 0.0, -STANDARD_GRAVITY))
    option.set("impratio", _fmt(params.friction_impedance_ratio))
    option.set("iterations", str(params.solver_iterations))
    option.set("tolerance", _fmt(params.solver_tolerance))
    option.set("noslip_iterations", str(params.noslip_iterations))
    _one(root, "size").set("nuserdata", str(int(nuserdata)))
    mu = params.robot.pad.friction
    imp = params.contact_impedance
    for pair in root.findall("contact/pair"):
        pair.set("friction", _fmt(mu, mu, 0.005, 1e-4, 1e-4))
        pair.set("solref", _fmt(params.contact_time_constant, params.contact_damping_ratio))
        pair.set("solimp", _fmt(imp, imp, *_SOLIMP_SHAPE))
    keyframe = ET.SubElement(root, "keyframe")
    keyframe.append(_home_key(ET.fromstring(robot_xml), params.robot, home))
    return ET.tostring(root, encoding="unicode"), {ROBOT_FILE: robot_xml.encode()}
