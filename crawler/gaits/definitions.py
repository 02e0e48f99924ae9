"""Open-loop gaits of the crawler robot (docs/physics.md) as data.

A gait is a frozen dataclass that names one periodic control cycle of
`Crawler-v0` (envs.crawler_v0.CrawlerEnv) and saves to and loads from JSON, so
that sweeps and reports can name it:

* `LocalGait` (active nudging, env `gait="local"`): the central bellow pushes
  the hole open (the lattice snaps from the symmetric to the sheared state)
  and, after the pads are swapped, pulls it shut (it snaps back);
* `GlobalGait` (env `gait="global"`): the compression servo raises eps from a
  low level (unbuckled) to a high one (sheared) and, after the pad swap,
  lowers it again.

Both cycles have two strokes with the same pad sequence. A cycle starts and
ends at the rest command `rest_action` (both pads pressed, drive at rest, the
env's home state). Each stroke: release the free pad (`pad_time`), run the
drive phases (the other fixture is held by its pad and the free one slides),
press the free pad again (`pad_time`). Stroke 1 switches the lattice into the
sheared state, stroke 2 back.

Direction: x_top - x_bottom = gamma H, so in a stroke that raises gamma by
g > 0 the free fixture moves by g H towards -x if it is the bottom one and
towards +x if it is the top one. `shear_sign` is the sign of gamma in the
sheared state the lattice switches to (the design's bias; +1 for the
analytic TEST law); to travel along `direction` the free pad of stroke 1 is
the top one when direction == shear_sign, else the bottom one. Swapping the
pad order reverses the robot.

Commands are in the env's action units (`ACTION_NAMES` order): drive = central
bellow force demand (N, + opens the hole; a force-controlled bellow), target hole
opening delta (m; a displacement-controlled bellow, RobotParams.bellow.control =
"displacement") or target compression eps (1); pads = inflation command in [0, 1]. `cycle_actions(dt)` gives one cycle as per-env-step
actions; the schedule language is `Phase` + `control_table`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from crawler.robot.law import LatticeLaw
from crawler.robot.states import StateSearch, local_switching
from crawler.robot.params import BELLOW_CONTROLS, SERVO_CONTROLS, LatticeParams

ACTION_NAMES = ("drive", "pad_top", "pad_bottom")  # CrawlerEnv action order
GAIT_FORMAT = "crawler-gait"
GAIT_VERSION = 1


@dataclass(frozen=True)
class Phase:
    """A phase of a scripted control schedule.

    Attributes:
        duration: length of the phase (s).
        targets: actuator name -> command reached at the end of the ramp
            (units of that actuator's ctrl: pad inflation in [0, 1], bellow force in N).
        ramp: time over which commands move linearly from their previous value (s);
            0 switches them at the phase start.
    """

    duration: float
    targets: tuple[tuple[str, float], ...]
    ramp: float = 0.0

    def __post_init__(self) -> None:
        if not (self.duration > 0.0 and 0.0 <= self.ramp <= self.duration):
            raise ValueError(f"Phase needs duration > 0 and 0 <= ramp <= duration, got {self}")


def control_table(actuator_names: tuple[str, ...], start: np.ndarray, phases: tuple[Phase, ...], timestep: float) -> np.ndarray:
    """Per-step commands (nstep, nu) of a phase schedule, starting from commands `start`.

    Row k holds the commands for the step ending at the k+1-th time step; each
    phase lasts round(duration / timestep) steps.
    """
    rows, ctrl = [], np.array(start, dtype=float)
    for phase in phases:
        n, n_ramp = round(phase.duration / timestep), round(phase.ramp / timestep)
        begin = ctrl.copy()
        for name, value in phase.targets:
            ctrl[actuator_names.index(name)] = value
        step = np.arange(1, n + 1)[:, None]
        weight = np.minimum(step / n_ramp, 1.0) if n_ramp else np.ones_like(step, dtype=float)
        rows.append(begin + weight * (ctrl - begin))
    return np.concatenate(rows)


@dataclass(frozen=True)
class Stroke:
    """One stroke of a gait cycle.

    Attributes:
        free_pad: the pad released during the stroke ("pad_top" or "pad_bottom");
            the other one holds its fixture.
        drive: the drive phases run while the free pad is released.
        mode_after: the lattice mode (envs.modes.LatticeMode value) expected at
            the end of the drive phases, at rest.
    """

    free_pad: str
    drive: tuple[Phase, ...]
    mode_after: str

    @property
    def held_fixture(self) -> str:
        """"top" or "bottom": the fixture held by its pad during the stroke."""
        return "bottom" if self.free_pad == "pad_top" else "top"


def _stroke_phases(stroke: Stroke, pad_time: float) -> tuple[Phase, ...]:
    """Release the free pad, run the drive phases, press the free pad."""
    return (Phase(pad_time, ((stroke.free_pad, 0.0),)), *stroke.drive, Phase(pad_time, ((stroke.free_pad, 1.0),)))


def _check_sign(owner: str, name: str, value) -> None:
    if isinstance(value, bool) or value not in (1, -1):
        raise ValueError(f"{owner}.{name} must be +1 or -1, got {value!r}")


def _check_amounts(owner: str, obj, names: tuple[str, ...], unit: str, positive: tuple[str, ...] = ()) -> None:
    """Each field in `names` a finite number >= 0 (in `unit`), and > 0 for those in `positive`."""
    for name in names:
        value = getattr(obj, name)
        bound = "> 0" if name in positive else ">= 0"
        number = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)
        if not number or value < 0.0 or (name in positive and value == 0.0):
            raise ValueError(f"{owner}.{name} must be a finite number {bound} {unit}, got {value!r}")


def _check_mode_fields(owner: str, control_field: str, control, choices: tuple[str, ...], needs: str,
                       names: tuple[str, ...], values: tuple) -> bool:
    """ValueError unless `control` is one of `choices` and the fields `names` (their `values`) are None unless
    control == needs, and finite numbers when it is; True when they are used."""
    if control not in choices:
        raise ValueError(f"{owner}.{control_field} must be one of {choices}, got {control!r}")
    listed = " and ".join(names)
    if control != needs:
        if any(v is not None for v in values):
            raise ValueError(f"{owner}.{listed} are for {control_field}={needs!r}; leave them None")
        return False
    if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in values):
        raise ValueError(f"{owner} in {needs} control needs finite {listed}, got {values!r}")
    return True


def _check_made_for(owner: str, made_for) -> None:
    if not isinstance(made_for, str):
        raise ValueError(f"{owner}.made_for must be a force law name (str, '' for any law), got {made_for!r}")


class _GaitData:
    """JSON I/O and the cycle schedule shared by the gait dataclasses."""

    kind: ClassVar[str]  # "local" or "global": the JSON kind and the env's `gait`
    _durations: ClassVar[tuple[str, ...]]  # fields that are times (s), scaled by with_period
    pad_time: float
    direction: int
    shear_sign: int

    # -- the cycle ---------------------------------------------------------------------
    @property
    def env_gait(self) -> str:
        """The CrawlerEnv `gait` this gait runs on."""
        return self.kind

    @property
    def rest_action(self) -> np.ndarray:
        """The command at the cycle boundaries (env action order): drive at rest, both pads pressed."""
        return np.array([self._drive_rest, 1.0, 1.0])

    def strokes(self) -> tuple[Stroke, Stroke]:
        """(stroke 1 into the sheared state, stroke 2 back)."""
        raise NotImplementedError

    def _strokes(self, drive_1: tuple[Phase, ...], drive_2: tuple[Phase, ...], mode_2: str) -> tuple[Stroke, Stroke]:
        """Stroke 1 (the pad of the travel direction free) into the sheared state, stroke 2 back to mode_2."""
        first = "pad_top" if self.direction == self.shear_sign else "pad_bottom"
        second = "pad_bottom" if first == "pad_top" else "pad_top"
        sheared = "sheared_right" if self.shear_sign > 0 else "sheared_left"
        return Stroke(first, drive_1, sheared), Stroke(second, drive_2, mode_2)

    def _check_timing_and_signs(self) -> None:
        owner = type(self).__name__
        _check_amounts(owner, self, self._durations, "s", positive=("pad_time",))
        _check_sign(owner, "direction", self.direction)
        _check_sign(owner, "shear_sign", self.shear_sign)

    def phases(self, drive: str = "drive") -> tuple[Phase, ...]:
        """One cycle as phases over (`drive`, "pad_top", "pad_bottom"), from `rest_action`."""
        out: list[Phase] = []
        for stroke in self.strokes():
            renamed = tuple(
                dataclasses.replace(p, targets=tuple((drive if n == "drive" else n, v) for n, v in p.targets))
                for p in stroke.drive
            )
            out += _stroke_phases(dataclasses.replace(stroke, drive=renamed), self.pad_time)
        return tuple(out)

    @property
    def period(self) -> float:
        """Duration of one cycle (s)."""
        return sum(p.duration for p in self.phases())

    def phase_steps(self, dt: float) -> np.ndarray:
        """Number of env steps of each phase of `phases()` at env step dt (s).

        Raises:
            ValueError: dt is not positive, or a phase is shorter than one env step.
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"env step dt must be a positive number of seconds, got {dt!r}")
        steps = np.array([round(p.duration / dt) for p in self.phases()])
        if steps.min() < 1:
            shortest = min(p.duration for p in self.phases())
            raise ValueError(f"{type(self).__name__} has a phase of {shortest} s, shorter than the env step {dt} s")
        return steps

    def cycle_actions(self, dt: float) -> np.ndarray:
        """One cycle as env actions (n_steps, 3) in `ACTION_NAMES` order, one row per env step of dt (s).

        The last row is `rest_action`, so cycles tile: `np.tile(a, (n_cycles, 1))`.
        Each phase lasts round(duration / dt) steps (see `phase_steps`).
        """
        self.phase_steps(dt)
        return control_table(ACTION_NAMES, self.rest_action, self.phases(), dt)

    def with_period(self, period: float):
        """This gait with every duration scaled so that one cycle lasts `period` (s)."""
        if isinstance(period, bool) or not isinstance(period, int | float) or not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be a positive number of seconds, got {period!r}")
        factor = period / self.period
        return dataclasses.replace(self, **{name: getattr(self, name) * factor for name in self._durations})

    # -- JSON --------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """{"format", "version", "kind", "params"}: the JSON record of this gait."""
        return {"format": GAIT_FORMAT, "version": GAIT_VERSION, "kind": self.kind, "params": dataclasses.asdict(self)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    def save(self, path: str | Path) -> Path:
        """Write the gait as JSON to `path`; returns the path."""
        path = Path(path)
        path.write_text(self.to_json() + "\n")
        return path

    @classmethod
    def from_dict(cls, record) -> _GaitData:
        """The gait of a `to_dict` record; ValueError for a foreign or mismatched record."""
        gait = gait_from_dict(record)
        if not isinstance(gait, cls):
            raise ValueError(f"the record holds a {gait.kind!r} gait, not a {cls.kind!r} one ({cls.__name__})")
        return gait

    @classmethod
    def from_json(cls, text: str) -> _GaitData:
        return cls.from_dict(_parse(text))

    @classmethod
    def load(cls, path: str | Path) -> _GaitData:
        """Read a gait saved by `save`; ValueError for a foreign file (naming it)."""
        return _load(path, cls.from_dict)


@dataclass(frozen=True)
class LocalGait(_GaitData):
    """The active-nudging gait (docs/physics.md) on a CrawlerEnv with gait="local".

    Force control (`bellow_control` "force", a pressure-driven bellow; the env's
    RobotParams.bellow.control must match): stroke 1: the free pad released, the
    bellow force ramps to +push_force in bellow_ramp, holds bellow_hold, ramps back
    to 0 in bellow_ramp and rests bellow_hold (the lattice snaps symmetric ->
    sheared); the free pad pressed. Stroke 2: the other pad released, the same with
    -pull_force (the closing pull returns the lattice to the symmetric state).
    Period = 4 (bellow_ramp + bellow_hold + pad_time).

    Displacement control ("displacement", a prescribed plate stroke): the drive
    command is the hole opening delta (m). Stroke 1 ramps it from stroke_closed to
    stroke_open in bellow_ramp and holds bellow_hold (the lattice follows its
    equilibrium path from the symmetric to the sheared state, nothing snaps);
    stroke 2 ramps it back to stroke_closed and holds. Period =
    2 (bellow_ramp + bellow_hold) + 4 pad_time.

    Attributes:
        push_force: opening force demand of stroke 1 (N, > 0; force control).
        pull_force: closing force magnitude of stroke 2 (N, >= 0; applied as -pull_force).
            The 6 N defaults suit the analytic TEST law (switching forces +-2.7 N at
            eps = 0.06); `for_law` derives both from a law's switching forces.
        bellow_ramp: time of each bellow force ramp (s, >= 0).
        bellow_hold: time the bellow force is held after each ramp (s, >= 0);
            bellow_ramp + bellow_hold > 0.
        pad_time: duration of each pad release and press phase (s, > 0); the pads'
            pneumatic time constant is 0.05 s by default.
        direction: direction of travel along x, +1 or -1 (reversal = swapped pad order).
        shear_sign: sign of gamma in the sheared state the lattice switches to, +1 or -1.
        bellow_control: "force" or "displacement" (BELLOW_CONTROLS).
        stroke_open, stroke_closed: displacement control only: the hole opening delta (m)
            of the sheared and of the symmetric rest state the strokes move between
            (stroke_open > stroke_closed); None in force control.
        made_for: the name (LatticeLaw.name) of the force law the gait was derived for
            (`for_law` writes it); run_gait refuses to run it on another law. "" (default):
            not derived from a law; then run_gait refuses the class-default bellow forces
            (made for the analytic TEST law) on a fitted law (DEFAULTS_MADE_FOR).
    """

    kind: ClassVar[str] = "local"
    _durations: ClassVar[tuple[str, ...]] = ("bellow_ramp", "bellow_hold", "pad_time")

    push_force: float = 6.0
    pull_force: float = 6.0
    bellow_ramp: float = 0.5
    bellow_hold: float = 1.0
    pad_time: float = 0.2
    direction: int = 1
    shear_sign: int = 1
    bellow_control: str = "force"
    stroke_open: float | None = None
    stroke_closed: float | None = None
    made_for: str = ""

    def __post_init__(self) -> None:
        _check_amounts("LocalGait", self, ("push_force", "pull_force"), "N", positive=("push_force",))
        self._check_timing_and_signs()
        if self.bellow_ramp + self.bellow_hold <= 0.0:
            raise ValueError("LocalGait needs bellow_ramp + bellow_hold > 0 s")
        strokes = (self.stroke_open, self.stroke_closed)
        if _check_mode_fields("LocalGait", "bellow_control", self.bellow_control, BELLOW_CONTROLS, "displacement",
                              ("stroke_open", "stroke_closed"), strokes) and not self.stroke_open > self.stroke_closed:
            raise ValueError(f"LocalGait in displacement control needs stroke_open > stroke_closed (m), got {strokes!r}")
        _check_made_for("LocalGait", self.made_for)

    @property
    def _drive_rest(self) -> float:
        return 0.0 if self.bellow_control == "force" else float(self.stroke_closed)

    @classmethod
    def for_law(
        cls,
        law: LatticeLaw,
        lattice: LatticeParams = LatticeParams(),
        push_margin: float = 1.1,
        pull_margin: float = 2.0,
        symmetric_start: tuple[float, float] | None = None,
        search: StateSearch = StateSearch(),
        **fields,
    ) -> LocalGait:
        """The local gait whose bellow forces are margins over the law's switching forces.

        `crawler.robot.states.local_switching(law, lattice.compression, symmetric_start)` gives the
        forward switching force f_fwd > 0 and the return one f_ret < 0 (dimensionless,
        f = dw/ddelta_bar); at robot scale a hole force f is the bellow force
        F = f E / (2 r) (N), E = lattice.energy_scale = mu L^2 depth (J) and
        r = lattice.hole_radius (m). Then push_force = push_margin F_fwd and
        pull_force = pull_margin |F_ret| (N), and shear_sign is the sign of gamma in the
        law's sheared state.

        Args:
            law: the robot's force law (a `crawler.robot.law.LatticeLaw`).
            lattice: the robot's lattice: its compression (eps) and the scale of the forces.
            push_margin, pull_margin: factors (> 1) over the switching forces; the default push
                margin 1.1 keeps the shipped robot law's hole opening inside its fitted box during the
                forward snap's ringing with the FE-identified (lightly damped) lattice: with 1.3 the
                opening passes the box edge delta_bar = 0.3 for 3 physics steps per two cycles, with
                1.5 it reached 0.307.
            symmetric_start: guess of the symmetric rest state for a law whose natural
                rest path does not reach it (see `crawler.robot.states.local_switching`).
            search: numerical settings of the law's state computations.
            **fields: the other LocalGait fields (timing, direction).

        Raises:
            ValueError: a margin is not a finite number > 1, `fields` names a field
                derived from the law, or the law has no switching cycle at the
                compression (the message of `local_switching`).
        """
        derived = sorted({"push_force", "pull_force", "shear_sign", "stroke_open", "stroke_closed", "made_for"} & set(fields))
        if derived:
            raise ValueError(f"LocalGait.for_law derives {derived} from the law; pass the other fields only")
        for name, margin in (("push_margin", push_margin), ("pull_margin", pull_margin)):
            if isinstance(margin, bool) or not isinstance(margin, int | float) or not (math.isfinite(margin) and margin > 1.0):
                raise ValueError(f"LocalGait.for_law {name} must be a finite number > 1, got {margin!r}")
        if not isinstance(lattice, LatticeParams):
            raise ValueError(f"LocalGait.for_law lattice must be a LatticeParams, got {type(lattice).__name__}")
        switching = local_switching(law, lattice.compression, symmetric_start, options=search)
        newtons = lattice.hole_force_scale  # N per unit hole force f
        if fields.get("bellow_control") == "displacement":
            two_r = 2.0 * lattice.hole_radius
            fields = {"stroke_open": switching.sheared[1] * two_r, "stroke_closed": switching.symmetric[1] * two_r,
                      **fields}
        return cls(
            push_force=push_margin * switching.forward.force * newtons,
            pull_force=pull_margin * abs(switching.back.force) * newtons,
            shear_sign=switching.shear_sign,
            made_for=law.name,
            **fields,
        )

    def strokes(self) -> tuple[Stroke, Stroke]:
        ramp, duration = self.bellow_ramp, self.bellow_ramp + self.bellow_hold
        if self.bellow_control == "displacement":
            return self._strokes((Phase(duration, (("drive", self.stroke_open),), ramp),),
                                 (Phase(duration, (("drive", self.stroke_closed),), ramp),), "symmetric")

        def bellow(force: float) -> tuple[Phase, Phase]:
            return Phase(duration, (("drive", force),), ramp), Phase(duration, (("drive", 0.0),), ramp)

        return self._strokes(bellow(self.push_force), bellow(-self.pull_force), "symmetric")


@dataclass(frozen=True)
class GlobalGait(_GaitData):
    """The global-compression gait on a CrawlerEnv with gait="global".

    Stroke 1: the free pad released, the target compression ramps from
    compression_low to compression_high in ramp_up and holds `hold` (the lattice
    goes unbuckled -> sheared); the free pad pressed. Stroke 2: the other pad
    released, back to compression_low in ramp_down, hold. Period =
    ramp_up + ramp_down + 2 hold + 4 pad_time. The env must start at
    compression_low (CrawlerEnv `compression`).

    Force control (`servo_control` "force", a prescribed compressive load; the env's
    RobotParams.compression_drive.control must match): the drive command is the load (N),
    ramped the same way between load_low and load_high, the lattice's loads at
    compression_low and compression_high (global_gait_for derives them from the law's path;
    crawler.robot.load_control: the lattice reaches compression_high only if that load
    exceeds every load on the path before it).

    Attributes:
        compression_low, compression_high: the two compression levels eps (1),
            0 < low < high < 0.5.
        ramp_up, ramp_down: ramp times of the compression command (s, >= 0).
        hold: rest after each ramp (s, >= 0); ramp + hold > 0 for each stroke.
        pad_time: duration of each pad release and press phase (s, > 0).
        direction: direction of travel along x, +1 or -1.
        shear_sign: sign of gamma in the sheared state, +1 or -1.
        made_for: the name (LatticeLaw.name) of the force law the gait was derived for
            (crawler.gaits.run.global_gait_for writes it); run_gait refuses to run it on
            another law. "" (default): not derived from a law; then run_gait refuses the
            class-default compressions (made for the pitchfork TEST law) on a fitted law.
        servo_control: "displacement" (default) or "force" (SERVO_CONTROLS).
        load_low, load_high: force control only: the compressive loads (N, 0 < low < high) of
            the two levels; None in displacement control.
    """

    kind: ClassVar[str] = "global"
    _durations: ClassVar[tuple[str, ...]] = ("ramp_up", "ramp_down", "hold", "pad_time")

    compression_low: float = 0.01
    compression_high: float = 0.08
    ramp_up: float = 1.0
    ramp_down: float = 1.0
    hold: float = 1.0
    pad_time: float = 0.2
    direction: int = 1
    shear_sign: int = 1
    made_for: str = ""
    servo_control: str = "displacement"
    load_low: float | None = None
    load_high: float | None = None

    def __post_init__(self) -> None:
        _check_made_for("GlobalGait", self.made_for)
        loads = (self.load_low, self.load_high)
        if _check_mode_fields("GlobalGait", "servo_control", self.servo_control, SERVO_CONTROLS, "force",
                              ("load_low", "load_high"), loads) and not 0.0 < self.load_low < self.load_high:
            raise ValueError(f"GlobalGait in force control needs loads 0 < load_low < load_high (N), got {loads!r}")
        low, high = self.compression_low, self.compression_high
        _check_amounts("GlobalGait", self, ("compression_low", "compression_high"), "(compression eps)")
        if not 0.0 < low < high < 0.5:
            raise ValueError(f"GlobalGait needs 0 < compression_low < compression_high < 0.5, got {low!r}, {high!r}")
        self._check_timing_and_signs()
        if min(self.ramp_up, self.ramp_down) + self.hold <= 0.0:
            raise ValueError("GlobalGait needs ramp_up + hold > 0 s and ramp_down + hold > 0 s")

    @property
    def _levels(self) -> tuple[float, float]:
        """The drive's (low, high) commands: compressions, or loads (N) in force control."""
        if self.servo_control == "force":
            return float(self.load_low), float(self.load_high)
        return self.compression_low, self.compression_high

    @property
    def _drive_rest(self) -> float:
        return self._levels[0]

    def strokes(self) -> tuple[Stroke, Stroke]:
        low, high = self._levels
        up = Phase(self.ramp_up + self.hold, (("drive", high),), self.ramp_up)
        down = Phase(self.ramp_down + self.hold, (("drive", low),), self.ramp_down)
        return self._strokes((up,), (down,), "unbuckled")


GAITS: dict[str, type[_GaitData]] = {"local": LocalGait, "global": GlobalGait}
#: The TEST law each gait's class defaults of its law-derived fields were tuned to, and those fields.
DEFAULTS_MADE_FOR = {
    "local": ("the analytic TEST law (crawler.robot.testing.AnalyticTestLaw)", ("push_force", "pull_force", "shear_sign")),
    "global": ("the pitchfork TEST law (crawler.robot.testing.PitchforkTestLaw)",
               ("compression_low", "compression_high", "shear_sign")),
}
Gait = LocalGait | GlobalGait


def _parse(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not a {GAIT_FORMAT!r} JSON record: {exc}") from exc


def _load(path: str | Path, convert):
    """convert(record) of the JSON file at `path`; ValueErrors name the file."""
    try:
        return convert(_parse(Path(path).read_text()))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc


def gait_from_dict(record) -> Gait:
    """The LocalGait or GlobalGait of a `to_dict` record.

    Raises:
        ValueError: not a gait record (format), another version, an unknown
            kind, or unknown or invalid parameters.
    """
    if not isinstance(record, dict) or record.get("format") != GAIT_FORMAT:
        found = record.get("format") if isinstance(record, dict) else type(record).__name__
        raise ValueError(f"not a gait record: format must be {GAIT_FORMAT!r}, got {found!r}")
    if record.get("version") != GAIT_VERSION:
        raise ValueError(f"gait record version {record.get('version')!r} not supported (this code reads {GAIT_VERSION})")
    cls = GAITS.get(record.get("kind"))
    if cls is None:
        raise ValueError(f"gait record kind must be one of {sorted(GAITS)}, got {record.get('kind')!r}")
    params = record.get("params")
    allowed = [f.name for f in dataclasses.fields(cls)]
    if not isinstance(params, dict) or set(params) - set(allowed):
        unknown = sorted(set(params) - set(allowed)) if isinstance(params, dict) else params
        raise ValueError(f"{cls.__name__} record has unknown params {unknown!r}; allowed: {allowed}")
    return cls(**params)


def gait_from_json(text: str) -> Gait:
    """The gait of a JSON text written by `to_json` (either kind)."""
    return gait_from_dict(_parse(text))


def load_gait(path: str | Path) -> Gait:
    """Read a gait file written by `save` (either kind); ValueError for a foreign file."""
    return _load(path, gait_from_dict)


def switch_cycle(push_force: float, pull_force: float, hold: float = 4.0, ramp: float = 1.0, pads: float = 0.5) -> tuple[Phase, ...]:
    """The local gait's scripted switch cycle from home (both pads pressed), over scene actuator names.

    Bottom pad off; push the hole open to push_force (N) and back to 0 (snap to
    the sheared state, the bottom fixture slides); bottom pad on, top pad off;
    pull to -pull_force and back to 0 (snap back, the top fixture slides); top
    pad on. Each bellow ramp takes `ramp` s and is followed by `hold` s to settle.
    The `LocalGait` with direction -1 (shear_sign +1), as phases of the "bellow" actuator.
    """
    gait = LocalGait(push_force, pull_force, bellow_ramp=ramp, bellow_hold=hold, pad_time=pads, direction=-1, shear_sign=1)
    return gait.phases(drive="bellow")
