"""Weights files: the network in safetensors, with JSON metadata that ties it to one arm.

A file records the arm's MJCF (its files and their sha256), its n hinges by name, each
joint's umax and, for a single hinge, the constants of eq. (30); a load checks them
against the scenario's arm. Files written before n joints (models/paper_weights.safetensors)
hold one hinge and no names, and load as they always did.

The shipped files are found by the arm: `default_path` picks the file in models/ whose
recorded MJCF sha256 is the scenario's (paper_weights, two_link_weights and
seven_link_weights for scene.xml, two_link_scene.xml and seven_link_scene.xml).
"""

from __future__ import annotations

import functools
import json
import math
import os
import re
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from safetensors import SafetensorError, safe_open
from safetensors.numpy import save_file

from arm_control import files
from arm_control.errors import ArmControlError, WeightsError
from arm_control.identification.network import Architecture, Network, Normalisation, NumpyEstimator
from arm_control.plant.mujoco_arm import mjcf_files, mjcf_sha256
from arm_control.resources import MODELS_DIR, SHIPPED_WEIGHTS, display_path
from arm_control.scenario.arm import plant_gain

if TYPE_CHECKING:
    from arm_control.scenario.spec import Scenario

#: What the `format` metadata entry of a weights file says.
FORMAT = "arm_control.network/1"
#: The safetensors metadata key holding the JSON metadata.
METADATA_KEY = "arm_control"
#: The arm constants a weights file records and a load compares, with their units.
ARM_FIELDS = {
    "mass": "kg",
    "length": "m",
    "inertia": "kg m^2",
    "damping": "N m s/rad",
    "gravity": "m/s^2",
    "umax": "N m",
}
#: Relative tolerance of that comparison.
ARM_RTOL = 1e-9


class WeightsWarning(UserWarning):
    """A weights file of another arm was loaded anyway (force=True)."""


def model_identity(path: str | Path, joints: tuple[str, ...], umax: Any) -> dict[str, Any]:
    """What ties a network to an arm: its MJCF (path, files, sha256), its hinges by name
    and each joint's umax, N m."""
    return {
        "model": display_path(Path(path)),
        "files": [display_path(f) for f in mjcf_files(path)],
        "sha256": mjcf_sha256(path),
        "n_joints": len(joints),
        "joints": list(joints),
        "umax_per_joint": [float(x) for x in np.atleast_1d(umax)],
        "gain": "physical",
    }


def arm_identity(scenario: Scenario) -> dict[str, Any]:
    """What ties a network to the scenario's arm: `model_identity` (the MJCF, the hinges'
    names, umax per joint), and for a single hinge the nominal constants m, l, I, d, g and
    umax read from the compiled model and the input gain ("paper" for the
    analytic-paper-gain plant, whose g is (1 + x1 + x2)/I).

    Raises:
        ModelError: the MJCF is missing or not an arm.
    """
    path = scenario.model_path
    arm = scenario.arm
    out = model_identity(path, arm.joints, arm.umax_per_joint)
    if arm.eq30 is not None:
        out["arm"] = {name: float(getattr(arm.eq30, name)) for name in ARM_FIELDS}
    out["gain"] = plant_gain(scenario)
    return out


def _hinges_text(n: int, names: Any) -> str:
    """n = 2 hinges (shoulder, elbow)."""
    named = f" ({', '.join(str(x) for x in names)})" if names else ""
    return f"n = {n} hinge{'s' if n != 1 else ''}{named}"


def save(
    path: str | Path, network: Network, metadata: dict[str, Any], *, replace: bool = True
) -> None:
    """Write the network and its metadata, atomically (a temporary file, then a rename).

    Args:
        path: the .safetensors file.
        network: the network.
        metadata: JSON-able facts to keep with it (scenario, arm identity, metrics, ...);
            the architecture and normalisation are added here.
        replace: False without --force: a file that appeared at `path` meanwhile is kept
            (see `files.atomic_write`).
    """
    path = Path(path)
    meta = dict(metadata)
    meta["format"] = FORMAT
    meta["architecture"] = {
        "hidden": network.arch.hidden,
        "g_min": network.arch.g_min,
        "joints": network.arch.joints,
        "activation": "tanh",
        "phi": "clip",
        "g": "diagonal of the input matrix M^-1",
        "layout": list(network.arch.shapes()),
    }
    meta["normalisation"] = network.norm.to_dict()
    blocks = {k: np.ascontiguousarray(v) for k, v in network.arch.split(network.params).items()}
    header = {"format": FORMAT, METADATA_KEY: json.dumps(meta)}

    def write(tmp: str) -> None:
        try:
            save_file(blocks, tmp, metadata=header)
        except SafetensorError as exc:
            # safetensors reports a failed write ("I/O error: No space left on device (os
            # error 28)") as its own error: turned into the OSError it is, which
            # atomic_write names with the output.
            found = re.search(r"os error (\d+)", str(exc))
            if found:
                code = int(found.group(1))
                raise OSError(code, os.strerror(code)) from None
            raise OSError(str(exc)) from None

    files.atomic_write(path, write, replace=replace)


#: The largest weights file read: the network is a few kB.
MAX_WEIGHTS_BYTES = 64 << 20


def read(path: str | Path) -> tuple[Network, dict[str, Any]]:
    """The network of a weights file and its metadata, without checking the arm.

    Raises:
        WeightsError: the file is missing, corrupt, or its tensors have the wrong shapes.
    """
    p = Path(path)
    files.check_input(p, "weights file", MAX_WEIGHTS_BYTES, WeightsError)
    if p.is_dir():
        raise WeightsError(f"{p}: is a folder, not a weights file; give the .safetensors file")
    if not p.is_file():
        raise WeightsError(f"{p}: weights file not found")
    try:
        with safe_open(str(p), framework="np") as f:
            raw_meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118
    except Exception as exc:  # safetensors raises its own and several builtin types
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise WeightsError(f"{p}: not a readable safetensors file ({first})") from None
    if raw_meta.get("format") != FORMAT or METADATA_KEY not in raw_meta:
        raise WeightsError(
            f"{p}: not an arm_control weights file (format {raw_meta.get('format')!r})"
        )
    try:
        meta = json.loads(raw_meta[METADATA_KEY])
        if not isinstance(meta, dict):
            raise TypeError("the metadata is not a JSON object")
        joints = meta["architecture"].get("joints", 1)
        arch = Architecture(
            meta["architecture"]["hidden"], float(meta["architecture"]["g_min"]), joints
        )
        norm = Normalisation(**{k: _number_or_list(v) for k, v in meta["normalisation"].items()})
        if norm.joints != arch.joints:
            raise ValueError(
                f"the normalisation is for {norm.joints} joints, the architecture for {arch.joints}"
            )
        for key in ("mjcf",):
            if key in meta and not isinstance(meta[key], dict):
                raise TypeError(f"{key} must be a JSON object, got {type(meta[key]).__name__}")
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise WeightsError(f"{p}: corrupt metadata ({exc})") from None
    except RecursionError:  # json recurses into each nested list or object
        raise WeightsError(f"{p}: corrupt metadata (lists or objects nested too deeply)") from None
    shapes = arch.shapes()
    if set(tensors) != set(shapes):
        raise WeightsError(
            f"{p}: tensors are {', '.join(sorted(tensors)) or 'none'}; expected {', '.join(shapes)}"
        )
    for name, shape in shapes.items():
        if tuple(tensors[name].shape) != shape:
            raise WeightsError(
                f"{p}: {name} has shape {tuple(tensors[name].shape)}, expected {shape} "
                f"for hidden = {arch.hidden}"
                + (f" and {arch.joints} joints" if arch.joints != 1 else "")
            )
        if tensors[name].dtype not in (np.float64, np.float32):
            raise WeightsError(
                f"{p}: {name} has dtype {tensors[name].dtype}, expected float64 (or float32)"
            )
        if not np.all(np.isfinite(tensors[name])):
            raise WeightsError(f"{p}: {name} holds NaN or inf")
    return Network(arch, norm, arch.join(tensors)), meta


def _number_or_list(v: Any) -> float | tuple[float, ...]:
    if isinstance(v, list):
        return tuple(float(x) for x in v)
    return float(v)


def check_arm(
    meta: dict[str, Any], scenario: Scenario, *, force: bool = False, where: str = "weights"
) -> None:
    """Compare the arm a file was identified on with the scenario's.

    Raises:
        WeightsError: the number of hinges differs (always: such a network cannot run on
            the arm), or their names, the MJCF's sha256, umax or an arm constant differs
            (unless `force`, which warns with a WeightsWarning instead).
    """
    try:
        ident = arm_identity(scenario)
    except ArmControlError as exc:
        raise WeightsError(f"{where}: cannot read the scenario's arm ({exc})") from None
    stored = meta.get("mjcf", {})
    arch = meta.get("architecture", {})
    n_file = arch.get("joints", 1) if isinstance(arch, dict) else 1
    names_file = stored.get("joints")
    n_arm, names_arm = ident["n_joints"], ident["joints"]
    if n_file != n_arm:
        raise WeightsError(
            f"{where} were identified on {stored.get('model', 'another arm')} "
            f"({_hinges_text(n_file, names_file)}), not on {ident['model']} of scenario "
            f"{scenario.name!r} ({_hinges_text(n_arm, names_arm)}): a network of "
            f"{n_file} joints cannot run on {n_arm}; identify this arm (arm-control identify)"
        )
    problems = []
    if stored.get("sha256") != ident["sha256"]:
        problems.append(
            f"MJCF sha256 {str(stored.get('sha256'))[:12]} != {ident['sha256'][:12]} "
            f"of {ident['model']}"
        )
    if "arm" in ident:
        for name, unit in ARM_FIELDS.items():
            want = ident["arm"][name]
            arm = stored.get("arm")
            got = arm.get(name) if isinstance(arm, dict) else None
            if not isinstance(got, (int, float)) or not math.isclose(got, want, rel_tol=ARM_RTOL):
                problems.append(f"{name} {got} != {want:g} {unit}")
    else:
        got_u = stored.get("umax_per_joint")
        want_u = ident["umax_per_joint"]
        if not (
            isinstance(got_u, list)
            and len(got_u) == len(want_u)
            and all(
                isinstance(a, (int, float)) and math.isclose(a, b, rel_tol=ARM_RTOL)
                for a, b in zip(got_u, want_u, strict=True)
            )
        ):
            problems.append(f"umax per joint {got_u} != {want_u} N m")
    if names_file is not None and list(names_file) != list(names_arm):
        problems.append(f"hinges ({', '.join(names_file)}) != ({', '.join(names_arm)})")
    if stored.get("gain", "physical") != ident["gain"]:
        problems.append(f"input gain {stored.get('gain', 'physical')} != {ident['gain']}")
    if not problems:
        return
    msg = f"{where} belong to another arm than scenario {scenario.name!r}: " + "; ".join(problems)
    if not force:
        raise WeightsError(
            msg + "; run `arm-control identify --scenario SCENARIO --out FILE` for this arm's "
            "own network, or pass --force-weights to use them anyway"
        )
    warnings.warn(msg + "; used anyway (--force-weights)", WeightsWarning, stacklevel=3)


def load(path: str | Path, scenario: Scenario | None = None, *, force: bool = False) -> Network:
    """The network of a weights file, checked against the scenario's arm if one is given.

    Raises:
        WeightsError: the file is corrupt, has the wrong shapes, or belongs to another
            arm (unless `force`, which warns instead).
    """
    network, meta = read(path)
    if scenario is not None:
        check_arm(meta, scenario, force=force, where=str(path))
    return network


def partial_reason(meta: dict[str, Any]) -> str | None:
    """Why a weights file's network is not its search's result, or None: the search was
    interrupted (its metadata's status), so the network is the best of the generations
    that ran, e.g. "identified by a search interrupted at generation 697 of 3000"."""
    if meta.get("status") != "interrupted":
        return None
    ran = meta.get("generations")
    options = meta.get("options")
    planned = options.get("generations") if isinstance(options, dict) else None
    if isinstance(ran, int) and isinstance(planned, int):
        return f"identified by a search interrupted at generation {ran} of {planned}"
    return "identified by an interrupted search"


#: A held-out NMSE above this at any joint is a poor fit: the network misses a fifth of the
#: variance of that joint's acceleration (the shipped networks: at most 0.15, on seven links).
POOR_NMSE = 0.2
#: A learned torque limit further than this share from the arm's own is a poor fit (the
#: shipped networks: within 8%; an arm whose floor contacts were on: 3x off).
POOR_LEVEL = 0.2


def _numbers(value: Any) -> list[float | None]:
    items = value if isinstance(value, list) else [value]
    return [float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
            for v in items]  # fmt: skip


def poor_reason(meta: dict[str, Any], scenario: Scenario) -> str | None:
    """Why a weights file's network fits the scenario's arm poorly, or None: a held-out
    NMSE above POOR_NMSE at a joint, or a learned torque limit further than POOR_LEVEL from
    the joint's own (its saturation in this scenario), from the metadata `identify` wrote."""
    m = meta.get("metrics")
    if not isinstance(m, dict):
        return None
    got = m.get("metrics_per_joint")
    per: dict[str, Any] = got if isinstance(got, dict) else {}
    nmse = _numbers(per.get("nmse_heldout", m.get("nmse_heldout")))
    levels = _numbers(per.get("level", m.get("umax_hat")))
    arm = scenario.arm
    problems = []
    for j, v in zip(arm.joints, nmse, strict=False):
        if v is not None and v > POOR_NMSE:
            problems.append(f"held-out NMSE {v:.2g} at {j}")
    for j, a, u in zip(arm.joints, levels, arm.umax_per_joint, strict=False):
        if a is not None and abs(a - float(u)) > POOR_LEVEL * float(u):
            problems.append(f"a learned torque limit of {a:.3g} N m at {j}, not {float(u):g}")
    if not problems:
        return None
    shown = "; ".join(problems[:4]) + (
        f"; and {len(problems) - 4} more" if len(problems) > 4 else ""
    )
    return (
        f"fits the arm poorly ({shown}; the thresholds are NMSE {POOR_NMSE:g} and the limit "
        f"within {POOR_LEVEL:.0%})"
    )


def metadata(path: str | Path) -> dict[str, Any]:
    """The JSON metadata of a weights file.

    Raises:
        WeightsError: as `read`.
    """
    return read(path)[1]


def default_path(scenario: Scenario) -> Path:
    """The shipped weights of the scenario's arm: the file in models/ whose recorded MJCF
    sha256 is that of the scenario's model, else models/paper_weights.safetensors (which a
    load then refuses for another arm, naming both)."""
    try:
        sha = mjcf_sha256(scenario.model_path)
    except (ArmControlError, OSError):
        return SHIPPED_WEIGHTS
    for path in [SHIPPED_WEIGHTS, *sorted(MODELS_DIR.glob("*.safetensors"))]:
        if _recorded_sha(str(path), _stat(path)) == sha:
            return path
    return SHIPPED_WEIGHTS


def _stat(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=32)
def _recorded_sha(path: str, stat: object) -> str | None:
    """The MJCF sha256 a weights file records, None for a file that cannot be read."""
    try:
        mjcf = read(path)[1].get("mjcf", {})
    except WeightsError:
        return None
    return mjcf.get("sha256") if isinstance(mjcf, dict) else None


def load_estimator(path: str | Path, scenario: Scenario, *, force: bool = False) -> NumpyEstimator:
    """The network of a weights file as an estimator for the laws, checked against the arm.

    Raises:
        WeightsError: as `load`.
    """
    network = load(path, scenario, force=force)
    try:
        return network.estimator()
    except (OverflowError, ValueError) as exc:
        # Finite weights can still be out of range, e.g. rho past 709 overflows exp(rho).
        raise WeightsError(f"{path}: weights out of range for the network ({exc})") from None
