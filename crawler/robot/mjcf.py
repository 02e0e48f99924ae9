"""MJCF of the crawler, built procedurally from one base model.

The base model is `assets/crawler_robot.xml` (the robot) included by
`assets/crawler_scene.xml` (worktop, options, contact pairs), as in
dm_control's `suite/swimmer.py::_make_model`: the templates fix the
structure and the default classes by role (glide, pad, bellow, compression,
visual, collision); this module writes every number from `crawler.robot.params`
and removes what the scene's gait does not use, and what its `SceneContent` leaves out (visual
geoms, a pad's contact, the compression servo). Units: SI (the `crawler` package docstring).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

from fe_surrogate.law.force_law import ASSETS_DIR as ASSETS
from crawler.robot.params import STANDARD_GRAVITY, RobotParams, SceneParams

ROBOT_FILE = "crawler_robot.xml"
SCENE_FILE = "crawler_scene.xml"
HOME_KEY = "home"
# solimp width (m), midpoint and power of the transition from dmin to dmax: no effect, as dmin = dmax
# (SceneParams.contact_impedance)
_SOLIMP_SHAPE = (0.001, 0.5, 2.0)
PADS = ("pad_top", "pad_bottom")


@dataclass(frozen=True)
class SceneContent:
    """What a scene's MJCF includes besides the bodies, joints and actuators every run needs (the
    scene has no textures or materials to leave out).

    Attributes:
        visuals: the visual geoms (fixtures and pads, group 2; the worktop plane when no pad
            touches it). A scene no camera looks at needs none: they have no mass and no contacts,
            so leaving them out does not change the physics.
        pad_contacts: the pads with a worktop contact pair (and collision geom), of PADS. A pad
            that never touches the worktop (kept lifted) needs none; without it, a pressed pad
            falls through the worktop.
        servo: the global gait's compression servo (the compress slide and its position actuator);
            False welds the top fixture to its carriage, as in the local gait: a fixed-compression
            run (the local gait has no servo either way).
    """

    visuals: bool = True
    pad_contacts: tuple[str, ...] = PADS
    servo: bool = True

    def __post_init__(self) -> None:
        for name in ("visuals", "servo"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"SceneContent.{name} must be a bool, got {getattr(self, name)!r}")
        pads = tuple(self.pad_contacts)
        if any(p not in PADS for p in pads) or len(set(pads)) != len(pads):
            raise ValueError(f"SceneContent.pad_contacts must be distinct names of {PADS}, got {self.pad_contacts!r}")
        object.__setattr__(self, "pad_contacts", pads)


@dataclass(frozen=True)
class HomePose:
    """Lattice state of the home keyframe at the scene's compression.

    Attributes:
        gamma: shear u_s/H of the rest state (dimensionless).
        delta_bar: hole opening delta/(2r) of the rest state (dimensionless).
        pad_top, pad_bottom: slide positions of the pressed pads (m, negative:
            the contact's static penetration; found by settling, crawler.robot.scene).
        compression_load: the lattice's compressive force at rest (N, > 0 resists
            compression), which a force-controlled compression servo holds at home.
    At home both pads are pressed, the central bellow is off (a displacement-controlled one
    holds the rest opening), a force-controlled compression servo balances the lattice's load,
    and everything is at rest.
    """

    gamma: float
    delta_bar: float
    pad_top: float = 0.0
    pad_bottom: float = 0.0
    compression_load: float = 0.0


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


def robot_mjcf(robot: RobotParams, gait: str, content: SceneContent = SceneContent()) -> str:
    """The robot's MJCF for one gait ("local" or "global"), with what `content` includes."""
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
    servo = _one(compress, "position")
    if drive.control == "force":  # the load demand P (N, + compresses), filtered: F = p, dp/dt = (P - p)/timeconst
        servo.tag = "general"
        servo.attrib = {"dyntype": "filter", "dynprm": _fmt(drive.command_time_constant), "gainprm": "1",
                        "biastype": "none"}
    else:
        servo.set("kp", _fmt(drive.stiffness))
        servo.set("timeconst", _fmt(drive.command_time_constant))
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
    actuators = _one(root, "actuator")
    if gait not in ("local", "global"):
        raise ValueError(f"unknown gait {gait!r}")
    compress_actuator = _one(actuators, "position[@name='compress']")
    if drive.control == "force":
        compress_actuator.tag = "general"
        compress_actuator.set("ctrlrange", _fmt(0.0, drive.max_force))
    else:
        compress_actuator.set("ctrlrange", _fmt((drive.min_compression - eps0) * lattice.length,
                                                (drive.max_compression - eps0) * lattice.length))
    if gait == "local" or not content.servo:  # the top fixture welded to its carriage
        top.remove(_one(top, "joint[@name='compress']"))
        actuators.remove(compress_actuator)
    if gait == "global":
        actuators.remove(_one(actuators, "general[@name='bellow']"))
    for body in root.iter("body"):
        for geom in body.findall("geom"):
            visual = geom.get("class") == "visual"
            if (visual and not content.visuals) or (not visual and geom.get("name") not in content.pad_contacts):
                body.remove(geom)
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
    if robot.compression_drive.control == "force":  # the load servo holds the lattice's load
        ctrl_by_actuator["compress"] = home.compression_load
    qpos = [qpos_by_joint.get(name, 0.0) for name in joints]
    ctrl = [ctrl_by_actuator.get(a.get("name"), 0.0) for a in actuators]
    act = [ctrl_by_actuator.get(a.get("name"), 0.0) for a in actuators if a.get("class") in ("pad", "bellow", "compression")]
    key = ET.Element("key", name=HOME_KEY)
    key.set("qpos", _fmt(*qpos))
    key.set("qvel", _fmt(*([0.0] * len(joints))))
    key.set("ctrl", _fmt(*ctrl))
    key.set("act", _fmt(*act))
    return key


def scene_mjcf(params: SceneParams, home: HomePose, nuserdata: int, content: SceneContent = SceneContent()
               ) -> tuple[str, dict[str, bytes]]:
    """The scene's MJCF and the assets it includes, for `MjModel.from_xml_string`.

    Args:
        params: the scene.
        home: lattice rest state written into the home keyframe.
        nuserdata: size of mjData.userdata (the in-step energy ledger).
        content: what the MJCF includes (SceneContent).
    Returns:
        (scene XML, {robot file name: robot XML bytes}).
    """
    robot_xml = robot_mjcf(params.robot, params.gait, content)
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
    contact = _one(root, "contact")
    for pair in contact.findall("pair"):
        if pair.get("name") not in content.pad_contacts:
            contact.remove(pair)
            continue
        pair.set("friction", _fmt(mu, mu, 0.005, 1e-4, 1e-4))
        pair.set("solref", _fmt(params.contact_time_constant, params.contact_damping_ratio))
        pair.set("solimp", _fmt(imp, imp, *_SOLIMP_SHAPE))
    if not content.pad_contacts:
        root.remove(contact)
        if not content.visuals:  # the worktop only shows, and is touched by no pad
            worldbody = _one(root, "worldbody")
            worldbody.remove(_one(worldbody, "geom[@name='worktop']"))
    keyframe = ET.SubElement(root, "keyframe")
    keyframe.append(_home_key(ET.fromstring(robot_xml), params.robot, home))
    return ET.tostring(root, encoding="unicode"), {ROBOT_FILE: robot_xml.encode()}
