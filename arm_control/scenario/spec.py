"""Scenario files: TOML read with tomllib and checked before anything runs."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arm_control import checks, files
from arm_control.control.gains import AFSMCGains, MPCGains, PDGains, PlanGains, SMCGains
from arm_control.errors import ArmControlError, ModelError, ScenarioError
from arm_control.plant.joints import PerJoint, normalise, per_joint
from arm_control.plant.mujoco_arm import FROM_OVERRIDE, single_hinge_message
from arm_control.resources import DEFAULT_SCENARIO, MODELS_DIR
from arm_control.scenario.resolved import ResolvedArm, resolve
from arm_control.signals import reference as reference_mod
from arm_control.signals.disturbance import DisturbanceSpec
from arm_control.signals.reference import ReferenceSpec
from arm_control.signals.sensor import SensorSpec

PLANT_KINDS = ("mujoco", "analytic", "analytic-paper-gain")
#: rad: beyond this |theta| an arm is diverged (the loop's first divergence rule,
#: `closed_loop.core.DIVERGED_ANGLE`), so no run may start there.
DIVERGED_ANGLE = 100.0


@dataclass(frozen=True)
class PlantSpec:
    """Which plant, and how it differs from its model file.

    `umax` and `timestep` absent (None) mean the MJCF's own: the motor's ctrlrange x gear,
    and `<option timestep>`. Given, they override the MJCF.
    """

    kind: str = "mujoco"  # one of PLANT_KINDS
    model: str = "scene.xml"  # MJCF path (mujoco, and the source of the analytic plant's arm)
    umax: PerJoint | None = None  # N m at each joint; None: the MJCF's ctrlrange x gear
    timestep: float | None = None  # s, physics timestep; None: the MJCF's
    mass_scale: float = 1.0  # true mass / model-file mass (the mismatch scenarios)
    damping_scale: float = 1.0  # true damping / model-file damping

    #: The keys that may hold one number per joint.
    PER_JOINT = ("umax",)

    def __post_init__(self) -> None:
        normalise(self)
        if self.kind not in PLANT_KINDS:
            raise ValueError(f"kind must be one of {', '.join(PLANT_KINDS)}, got {self.kind!r}")
        if self.umax is not None:
            checks.numbers(self.umax, "umax", above=0)
        if self.timestep is not None:
            checks.number(self.timestep, "timestep", above=0)
        checks.number(self.mass_scale, "mass_scale", above=0)
        checks.number(self.damping_scale, "damping_scale", minimum=0)


@dataclass(frozen=True)
class InitialSpec:
    """The state at t = 0, per joint: one number for every joint, or one per joint."""

    theta: PerJoint = math.pi / 20  # rad
    omega: PerJoint = 0.0  # rad/s

    #: The keys that may hold one number per joint.
    PER_JOINT = ("theta", "omega")

    def __post_init__(self) -> None:
        normalise(self)
        for name in ("theta", "omega"):
            checks.numbers(getattr(self, name), name)


@dataclass(frozen=True)
class PayloadSpec:
    """A step change of the true mass (and inertia) of the last link (the whole arm of a
    single hinge), `MujocoArm.link_bodies[-1]`, during the run."""

    mass_scale: float = 1.0  # true mass after `time` / before it
    time: float = 5.0  # s

    def __post_init__(self) -> None:
        checks.number(self.mass_scale, "mass_scale", above=0)
        checks.number(self.time, "time", minimum=0)


@dataclass(frozen=True)
class RunSpec:
    duration: float = 10.0  # s
    control_dt: float = 0.001  # s, a whole multiple of the timestep
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("duration", "control_dt"):
            checks.number(getattr(self, name), name, above=0)
        checks.integer(self.seed, "seed", minimum=0)


@dataclass(frozen=True)
class ControllerSpec:
    """The gains of every law; each law reads its own table."""

    pd: PDGains = field(default_factory=PDGains)
    smc: SMCGains = field(default_factory=SMCGains)
    oracle: SMCGains = field(default_factory=SMCGains)
    afsmc: AFSMCGains = field(default_factory=AFSMCGains)
    mpc: MPCGains = field(default_factory=MPCGains)
    afsmc_plan: PlanGains = field(default_factory=PlanGains)


@dataclass(frozen=True)
class Scenario:
    """One run's specification: the plant, the signals, the duration and every law's gains."""

    name: str = "paper"
    path: str = ""  # the file it came from, "" if built in code
    plant: PlantSpec = field(default_factory=PlantSpec)
    initial: InitialSpec = field(default_factory=InitialSpec)
    reference: ReferenceSpec = field(default_factory=ReferenceSpec)
    disturbance: DisturbanceSpec = field(default_factory=DisturbanceSpec)
    payload: PayloadSpec = field(default_factory=PayloadSpec)
    sensor: SensorSpec = field(default_factory=SensorSpec)
    run: RunSpec = field(default_factory=RunSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)

    @property
    def arm(self) -> ResolvedArm:
        """The arm this scenario names, read from its MJCF (cached per file content)."""
        return resolve(
            self.model_path, self.plant.umax, self.plant.timestep, self.path or self.name
        )

    @property
    def umax(self) -> float:
        """The saturation at the joint, N m: [plant] umax, else the MJCF's ctrlrange x gear."""
        return self.arm.umax

    @property
    def timestep(self) -> float:
        """The physics timestep, s: [plant] timestep, else the MJCF's."""
        return self.arm.timestep

    @property
    def steps_per_tick(self) -> int:
        """Physics steps per control tick."""
        return int(round(self.run.control_dt / self.timestep))

    @property
    def ticks(self) -> int:
        """Control ticks of the run: duration / control_dt, rounded."""
        return int(round(self.run.duration / self.run.control_dt))

    @property
    def model_path(self) -> Path:
        """The MJCF file, resolved against the scenario's folder, then the shipped models/."""
        return resolve_model(self.plant.model, Path(self.path).parent if self.path else None)

    def check(self) -> Scenario:
        """This scenario, once its MJCF is read and the control rate fits its timestep.

        Raises:
            ModelError: the MJCF is missing or not an arm.
            ScenarioError: control_dt is not a whole multiple of the timestep, the run has
                no tick, a per-joint value is not one number or n, a reference or an initial
                angle leaves its joint's range, or an analytic plant is asked of n > 1 hinges.
        """
        label = self.path or self.name
        arm = self.arm  # read once: each read stats the MJCF's files
        h, dt = arm.timestep, self.run.control_dt
        ratio = dt / h
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ScenarioError(
                f"{label}: [run] control_dt = {dt} is not a whole multiple of the timestep "
                f"{h} s ({arm.timestep_source}); set control_dt to a multiple of {h:g} (or "
                "leave it out, for the timestep itself)"
            )
        if self.ticks < 1:
            raise ScenarioError(
                f"{label}: [run] duration = {self.run.duration} s is shorter than one control "
                f"tick ({dt} s): the run would have no tick"
            )
        if arm.n_joints > 1 and self.plant.kind != "mujoco":
            what = f"[plant] kind = {self.plant.kind!r}"
            raise ScenarioError(f"{label}: {single_hinge_message(what, arm.model, arm.n_joints)}")
        for table in ("initial", "reference", "disturbance"):
            for key in getattr(self, table).PER_JOINT:
                self._per_joint(arm, table, key)
        self._check_initial(arm, label)
        for law in dataclasses.fields(self.controller):
            gains = getattr(self.controller, law.name)
            for key in getattr(gains, "PER_JOINT", ()):
                self._resolve(arm, getattr(gains, key), f"[controller.{law.name}] {key}")
        self._check_ranges(arm, label)
        return self

    def per_joint(self, table: str, key: str) -> np.ndarray:
        """[table] key resolved against the arm: an (n,) array, joint i at [i].

        Raises:
            ScenarioError: a list that is not n long, naming the key and n.
        """
        return self._per_joint(self.arm, table, key)

    def _per_joint(self, arm: ResolvedArm, table: str, key: str) -> np.ndarray:
        return self._resolve(arm, getattr(getattr(self, table), key), f"[{table}] {key}")

    def _resolve(self, arm: ResolvedArm, value: Any, key: str) -> np.ndarray:
        try:
            return per_joint(value, arm.n_joints, key, arm.joints)
        except ValueError as exc:
            raise ScenarioError(f"{self.path or self.name}: {exc}") from None

    def single(self, table: str, key: str) -> float:
        """[table] key of a single-hinge arm, as a float, for code that runs on one hinge.

        Raises:
            ModelError: the arm has n > 1 hinges (the contract's one-line refusal).
            ScenarioError: a list that is not one number long.
        """
        arm = self.arm
        if arm.n_joints != 1:
            raise ModelError(
                single_hinge_message(
                    f"code that takes [{table}] {key} as one number", arm.model, arm.n_joints
                )
            )
        return float(self._per_joint(arm, table, key)[0])

    def _check_initial(self, arm: ResolvedArm, label: str) -> None:
        """The initial state is one a run can start from, or a one-line ScenarioError: an
        angle past the divergence rule (the run would be diverged before its first tick),
        or a velocity that carries the arm past it within the first control tick (MuJoCo
        resets a state past 1e10 in its first step, and would hide the divergence)."""
        theta0 = self._per_joint(arm, "initial", "theta")
        omega0 = self._per_joint(arm, "initial", "omega")
        dt = self.run.control_dt
        omega_max = 2 * DIVERGED_ANGLE / dt
        for i, name in enumerate(arm.joints):
            joint = f" of joint '{name}'" if arm.n_joints > 1 else ""
            if not abs(theta0[i]) <= DIVERGED_ANGLE:
                raise ScenarioError(
                    f"{label}: [initial] theta{joint} is {theta0[i]:.6g} rad, beyond the "
                    f"{DIVERGED_ANGLE:g} rad at which a run is diverged"
                )
            if not abs(omega0[i]) <= omega_max:
                raise ScenarioError(
                    f"{label}: [initial] omega{joint} is {omega0[i]:.6g} rad/s, which would "
                    f"carry the arm past the {DIVERGED_ANGLE:g} rad divergence rule within "
                    f"the first control tick ({dt:g} s); at most {omega_max:.6g} rad/s"
                )

    def _check_ranges(self, arm: ResolvedArm, label: str) -> None:
        """The reference's envelope and the initial angle of each limited joint lie in its
        range (jnt_range), or a one-line ScenarioError names the joint and the key."""
        if all(r is None for r in arm.joint_ranges):
            return
        lo, hi = reference_mod.envelope(self.reference, arm.n_joints)
        theta0 = self._per_joint(arm, "initial", "theta")
        for i, limits in enumerate(arm.joint_ranges):
            if limits is None:
                continue
            r_lo, r_hi = limits
            where = f"joint '{arm.joints[i]}'s range [{r_lo:.6g}, {r_hi:.6g}] rad ({arm.model})"
            if lo[i] < r_lo or hi[i] > r_hi:
                raise ScenarioError(
                    f"{label}: the [reference] of joint '{arm.joints[i]}' spans "
                    f"[{lo[i]:.6g}, {hi[i]:.6g}] rad, outside {where}; lower its amplitude "
                    "or move its offset"
                )
            if not r_lo <= theta0[i] <= r_hi:
                raise ScenarioError(
                    f"{label}: [initial] theta of joint '{arm.joints[i]}' is "
                    f"{theta0[i]:.6g} rad, outside {where}"
                )

    def content(self) -> dict[str, Any]:
        """What decides a run of this scenario, as data, the base of every content key:
        `to_dict` without its file paths, with the arm's constants read from its MJCF (one
        hinge: eq. (30)'s, "nominal_arm"; n > 1 hinges, whose rigid bodies are the arm: the
        sha256 of its MJCF files, "mjcf_sha256")."""
        from arm_control.plant.mujoco_arm import mjcf_sha256

        d = self.to_dict()
        d.pop("path", None)
        d["plant"].pop("model_path", None)
        if self.arm.n_joints == 1:
            d["nominal_arm"] = self.arm.nominal.as_floats()
        else:
            d["mjcf_sha256"] = mjcf_sha256(self.model_path)
        return d

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario, for the JSON outputs: each value and where it came from."""
        d = dataclasses.asdict(self)
        arm = self.arm
        single = arm.n_joints == 1
        d["plant"].update(
            model_path=str(self.model_path),
            umax=arm.umax if single else arm.umax_per_joint.tolist(),
            umax_source=arm.umax_source,
            timestep=arm.timestep,
            timestep_source=arm.timestep_source,
            gear=arm.gear if single else arm.gears.tolist(),
            integrator=arm.integrator,
        )
        if not single:  # a single hinge's dict stays as it was (the records hash it)
            d["plant"]["joints"] = list(arm.joints)
        if self.reference.phase == 0.0:  # the key that came with n joints, absent as before
            del d["reference"]["phase"]
        return d

    def replace(self, **tables: Any) -> Scenario:
        """A copy with some tables replaced, each given as a dataclass or a dict of changes
        (a table of tables, [controller], as a dict of dicts of changes)."""

        def changed(current: Any, value: Any) -> Any:
            if isinstance(value, list):
                # A per-joint list, as a JSON record holds it: the tuple a table's list gives.
                return tuple(value)
            if not isinstance(value, dict):
                return value
            return dataclasses.replace(
                current, **{k: changed(getattr(current, k), v) for k, v in value.items()}
            )

        changes = {name: changed(getattr(self, name), v) for name, v in tables.items()}
        return dataclasses.replace(self, **changes).check()


_TABLES: dict[str, type] = {
    "plant": PlantSpec,
    "initial": InitialSpec,
    "reference": ReferenceSpec,
    "disturbance": DisturbanceSpec,
    "payload": PayloadSpec,
    "sensor": SensorSpec,
    "run": RunSpec,
}
_CONTROLLER_TABLES: dict[str, type] = {
    "pd": PDGains,
    "smc": SMCGains,
    "oracle": SMCGains,
    "afsmc": AFSMCGains,
    "mpc": MPCGains,
    "afsmc_plan": PlanGains,
}


def resolve_model(model: str, folder: Path | None) -> Path:
    """A relative MJCF path against `folder` first, then the repository's models/."""
    p = Path(model).expanduser()
    if p.is_absolute():
        return p
    if folder is not None and (folder / p).exists():
        return (folder / p).resolve()
    return (MODELS_DIR / p).resolve()


def _key(name: str) -> str:
    """A TOML key as a message shows it: bare if it can be, else quoted (so that a key holding
    a line break or a control character stays on the message's one line)."""
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else json.dumps(name)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _type_name(t: type) -> str:
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}[t]


def _build(cls: type, table: Any, label: str, section: str) -> Any:
    """A `cls` from the TOML table [section] of file `label`, checking every key and type."""
    where = f"{label}: [{section}]"
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} must be a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    defaults = cls()
    kwargs: dict[str, Any] = {}
    for key, value in table.items():
        if key not in fields:
            raise ScenarioError(
                f"{label}: unknown key [{section}].{_key(key)}; known keys are: {', '.join(fields)}"
            )
        default = getattr(defaults, key)
        if key in getattr(cls, "PER_JOINT", ()) and isinstance(value, list):
            if not value or not all(_is_number(v) for v in value):
                raise ScenarioError(
                    f"{where}.{key} must be a number or a list of numbers (one per joint), "
                    f"got {value!r}"
                )
            kwargs[key] = tuple(float(v) for v in value)
            continue
        want = float if default is None else type(default)
        ok = isinstance(value, want) and not (want is not bool and isinstance(value, bool))
        if want is float and _is_number(value):
            value, ok = float(value), True
        if not ok:
            raise ScenarioError(f"{where}.{key} must be {_type_name(want)}, got {value!r}")
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def from_dict(data: dict[str, Any], *, name: str = "scenario", path: str = "") -> Scenario:
    """A checked Scenario from the parsed TOML `data`; errors name `path` or `name`."""
    label = path or name
    tables: dict[str, Any] = {}
    for key, value in data.items():
        if key in _TABLES:
            tables[key] = _build(_TABLES[key], value, label, key)
        elif key == "controller":
            if not isinstance(value, dict):
                raise ScenarioError(f"{label}: [controller] must be a table")
            laws = {}
            for law, gains in value.items():
                if law not in _CONTROLLER_TABLES:
                    raise ScenarioError(
                        f"{label}: unknown table [controller.{_key(law)}]; known: "
                        f"{', '.join(_CONTROLLER_TABLES)}"
                    )
                laws[law] = _build(_CONTROLLER_TABLES[law], gains, label, f"controller.{law}")
            tables["controller"] = ControllerSpec(**laws)
        elif key == "name":
            if not isinstance(value, str):
                raise ScenarioError(f"{label}: name must be a string, got {value!r}")
            if not value.isprintable():
                # It starts the header line and names the run in every table and report.
                raise ScenarioError(
                    f"{label}: name '{checks.printable(value)}' holds a control character "
                    "(a line break, a tab, an escape); give one line of printable text"
                )
            name = value
        else:
            raise ScenarioError(
                f"{label}: unknown table [{_key(key)}]; known tables are: name, "
                f"{', '.join(_TABLES)}, controller"
            )
    try:
        scenario = Scenario(name=name, path=path, **tables)
    except ValueError as exc:
        raise ScenarioError(f"{label}: {exc}") from None
    run = data.get("run")
    if not (isinstance(run, dict) and "control_dt" in run):
        # No control_dt given: the law runs at every physics step of the arm's own timestep
        # (an arm file with a 2 ms timestep is not refused for the 1 ms of the paper's).
        try:
            h = scenario.arm.timestep
        except ArmControlError:
            h = None  # the arm cannot be read: check() says why
        if h is not None:
            scenario = dataclasses.replace(
                scenario, run=dataclasses.replace(scenario.run, control_dt=float(h))
            )
    return scenario.check()


def from_record(data: dict[str, Any], *, name: str = "scenario") -> Scenario:
    """The scenario of a `Scenario.to_dict()` record (a results JSON's base_scenario): the
    entries it derived from the arm dropped, and umax and the timestep kept only where the
    scenario gave them, so that its `to_dict()` is the record again.

    Raises:
        ScenarioError: as `from_dict` (its model is looked up as a scenario's is).
    """
    d = json.loads(json.dumps(data))
    d.pop("path", None)
    plant = d.get("plant", {})
    for key in ("umax", "timestep"):
        if plant.get(f"{key}_source") != FROM_OVERRIDE:
            plant.pop(key, None)
    for key in ("model_path", "umax_source", "timestep_source", "gear", "integrator", "joints"):
        plant.pop(key, None)
    return from_dict(d, name=name)


#: The largest scenario file read: a TOML of a few tables is a few kB.
MAX_SCENARIO_BYTES = 1 << 20


def load(path: str | Path | None = None) -> Scenario:
    """Read and check a scenario file; None means the shipped default.

    Raises:
        ScenarioError: the file is missing, is not TOML, or holds a wrong key or value.
    """
    p = Path(path) if path is not None else DEFAULT_SCENARIO
    files.check_input(p, "scenario file", MAX_SCENARIO_BYTES, ScenarioError)
    try:
        raw = p.read_bytes()
    except IsADirectoryError:
        raise ScenarioError(f"{p}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read scenario file ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{p}: not a text file (byte {exc.start} is not UTF-8); a scenario is TOML"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML ({exc})") from None
    except RecursionError:  # tomllib recurses into each nested array or inline table
        raise ScenarioError(f"{p}: not valid TOML (arrays or tables nested too deeply)") from None
    if not data:
        # An empty file would silently run every default; saying so is kinder than guessing.
        raise ScenarioError(
            f"{p}: the scenario file is empty; give at least one table or key "
            f"(see {DEFAULT_SCENARIO.name} for every key)"
        )
    return from_dict(data, name=p.stem, path=str(p.resolve()))
