"""Weights files: round trip, and a WeightsError for corrupt, misshapen or foreign files."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from safetensors.numpy import save_file

from arm_control import __version__
from arm_control.errors import WeightsError
from arm_control.identification import weights
from arm_control.identification.network import Architecture, Network, Normalisation
from arm_control.resources import MODELS_DIR
from arm_control.scenario import spec as scenario

SHIPPED = MODELS_DIR / "paper_weights.safetensors"
NORM = Normalisation(0.0, 0.7, -0.3, 1.2, 15.8, -11.0, 22.0)

# A small arm of its own for the "another arm" case: same structure, other numbers.
OTHER_ARM = """
<mujoco model="other">
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link">
      <joint name="j" type="hinge" axis="0 -1 0" damping="1"/>
      <inertial pos="0.3 0 0" mass="1.5" diaginertia="0.01 0.01 0.01"/>
    </body>
  </worldbody>
  <actuator><motor name="mot" joint="j" gear="1" ctrlrange="-5 5"/></actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def paper() -> scenario.Scenario:
    return scenario.load(None)


def make_network(seed: int = 0, hidden: int = 6) -> Network:
    arch = Architecture(hidden=hidden)
    rng = np.random.default_rng(seed)
    return Network(arch, NORM, rng.uniform(-1, 1, arch.size))


def save(path: Path, net: Network, sc: scenario.Scenario) -> None:
    weights.save(
        path,
        net,
        {
            "mjcf": weights.arm_identity(sc),
            "seed": 3,
            "mode": "hybrid",
            "package_version": __version__,
        },
    )


def test_round_trip_keeps_weights_normalisation_and_metadata(tmp_path, paper):
    net = make_network()
    path = tmp_path / "w.safetensors"
    save(path, net, paper)
    back = weights.load(path, paper)
    assert_array_equal(back.params, net.params)
    assert back.norm == net.norm and back.arch == net.arch
    meta = weights.metadata(path)
    assert meta["seed"] == 3 and meta["mode"] == "hybrid"
    assert meta["mjcf"]["sha256"] == weights.mjcf_sha256(paper.model_path)
    assert meta["normalisation"]["v_scale"] == NORM.v_scale
    x = np.linspace(-1, 1, 7)
    assert_array_equal(back.estimator().fg(x, x)[0], net.estimator().fg(x, x)[0])
    assert not list(tmp_path.glob("*.tmp"))


def test_the_hash_covers_included_files(tmp_path):
    (tmp_path / "arm.xml").write_text("<mujoco/>")
    (tmp_path / "scene.xml").write_text('<mujoco><include file="arm.xml"/></mujoco>')
    files = weights.mjcf_files(tmp_path / "scene.xml")
    assert [f.name for f in files] == ["scene.xml", "arm.xml"]
    before = weights.mjcf_sha256(tmp_path / "scene.xml")
    (tmp_path / "arm.xml").write_text("<mujoco><!-- changed --></mujoco>")
    assert weights.mjcf_sha256(tmp_path / "scene.xml") != before


@pytest.mark.parametrize(
    "damage",
    [
        lambda b: b[: len(b) // 2],  # truncated
        lambda b: b"\x00" * 8 + b[8:],  # header length zeroed
        lambda b: b"not a weights file at all",
        lambda b: b"",
    ],
)
def test_a_corrupt_file_raises_weights_error(tmp_path, paper, damage):
    good = tmp_path / "good.safetensors"
    save(good, make_network(), paper)
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(damage(good.read_bytes()))
    with pytest.raises(WeightsError, match="bad.safetensors") as err:
        weights.load(bad, paper)
    assert "\n" not in str(err.value)


def test_missing_file_and_foreign_safetensors_raise(tmp_path, paper):
    with pytest.raises(WeightsError, match="not found"):
        weights.load(tmp_path / "none.safetensors", paper)
    plain = tmp_path / "plain.safetensors"
    save_file({"W1": np.zeros((6, 2))}, str(plain))
    with pytest.raises(WeightsError, match="not an arm_control weights file"):
        weights.load(plain, paper)


def _rewrite(src: Path, dst: Path, tensors=None, meta_change=None) -> None:  # type: ignore[no-untyped-def]
    """Copy a weights file, replacing some tensors or metadata entries."""
    net, meta = weights.read(src)
    blocks = {k: np.ascontiguousarray(v) for k, v in net.arch.split(net.params).items()}
    blocks.update(tensors or {})
    meta.update(meta_change or {})
    save_file(
        blocks, str(dst), metadata={"format": weights.FORMAT, "arm_control": json.dumps(meta)}
    )


def test_wrong_shapes_raise_weights_error(tmp_path, paper):
    good = tmp_path / "good.safetensors"
    save(good, make_network(hidden=6), paper)
    bad = tmp_path / "bad.safetensors"
    _rewrite(good, bad, tensors={"W1": np.zeros((3, 2))})
    with pytest.raises(WeightsError, match=r"W1 has shape \(3, 2\), expected \(6, 2\)"):
        weights.load(bad, paper)
    # Metadata that says 12 units over tensors for 6 is the same mistake.
    meta = weights.metadata(good)
    _rewrite(good, bad, meta_change={"architecture": {**meta["architecture"], "hidden": 12}})
    with pytest.raises(WeightsError, match="expected"):
        weights.load(bad, paper)
    _rewrite(good, bad, tensors={"extra": np.zeros(2)})
    with pytest.raises(WeightsError, match="tensors are"):
        weights.load(bad, paper)
    _rewrite(good, bad, tensors={"b1": np.full(6, np.nan)})
    with pytest.raises(WeightsError, match="NaN"):
        weights.load(bad, paper)


def test_another_arm_raises_and_force_turns_it_into_a_warning(tmp_path, paper):
    path = tmp_path / "w.safetensors"
    net = make_network()
    save(path, net, paper)
    other_umax = paper.replace(plant={"umax": 5.0})
    with pytest.raises(WeightsError, match=r"another arm.*umax 11.0 != 5 N m") as err:
        weights.load(path, other_umax)
    assert "\n" not in str(err.value) and "force" in str(err.value)
    mjcf = tmp_path / "other.xml"
    mjcf.write_text(OTHER_ARM)
    other_model = paper.replace(plant={"model": str(mjcf), "umax": 11.0, "timestep": 0.001})
    with pytest.raises(WeightsError, match="MJCF sha256.*mass 2.0 != 1.5 kg"):
        weights.load(path, other_model)
    with pytest.warns(weights.WeightsWarning, match="another arm.*used anyway"):
        forced = weights.load(path, other_model, force=True)
    assert_array_equal(forced.params, net.params)
    with pytest.warns(weights.WeightsWarning):
        weights.load_estimator(path, other_umax, force=True)


def test_the_same_arm_loads_without_a_warning(tmp_path, paper):
    path = tmp_path / "w.safetensors"
    save(path, make_network(), paper)
    # A mismatch scenario runs a heavier true arm on the same MJCF: the model file's
    # arm is what the weights belong to.
    heavy = paper.replace(plant={"mass_scale": 1.3})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        weights.load(path, heavy)
        weights.load(path, paper.replace(plant={"kind": "analytic"}))
    # The paper's input gain is another plant, though the MJCF is the same.
    with pytest.raises(WeightsError, match="input gain physical != paper"):
        weights.load(path, paper.replace(plant={"kind": "analytic-paper-gain"}))


def test_shipped_weights_load_for_the_default_scenario(paper):
    est = weights.load_estimator(SHIPPED, paper)
    meta = weights.metadata(SHIPPED)
    assert meta["package_version"] == __version__
    assert meta["scenario"] == "paper" and meta["mode"] == "hybrid"
    assert meta["mjcf"]["files"] == ["models/scene.xml", "models/arm.xml"]
    assert meta["mjcf"]["arm"]["umax"] == 11.0
    assert meta["metrics"]["nmse_heldout"] <= 1e-3
    f, g = est.fg(0.0, 0.0)
    # At rest and level the arm feels only gravity: f = -m g l / I, g = 1 / I.
    p = paper.plant
    assert p.kind == "mujoco"
    assert abs(f - (-2.0 * 9.8 * 0.4 / (4 / 3 * 2.0 * 0.4**2))) < 0.05
    assert abs(g - 1.0 / (4 / 3 * 2.0 * 0.4**2)) < 0.01
    assert abs(est.a - 11.0) < 0.05


def _interrupted_copy(tmp_path):
    """The shipped weights with the metadata of a search Ctrl-C stopped at 697 of 3000."""
    network, meta = weights.read(MODELS_DIR / "paper_weights.safetensors")
    meta = dict(meta, status="interrupted", generations=697)
    meta["options"] = dict(meta.get("options", {}), generations=3000)
    out = tmp_path / "partial.safetensors"
    weights.save(out, network, meta)
    return out


def test_interrupted_weights_are_named_on_the_header_and_refused_by_compare(tmp_path, capsys):
    # They were taken by simulate and compare without a word, and claims judged on them.
    from arm_control.cli import main as cli

    partial = _interrupted_copy(tmp_path)
    said = "identified by a search interrupted at generation 697 of 3000"
    assert weights.partial_reason(weights.metadata(partial)) == said
    assert (
        weights.partial_reason(weights.metadata(MODELS_DIR / "paper_weights.safetensors")) is None
    )
    code = cli.main(
        ["simulate", "--controller", "afsmc", "--weights", str(partial), "--duration", "0.05"]
    )
    out = capsys.readouterr().out
    header = out.splitlines()[0]
    assert code == 0 and header.startswith("scenario ") and f"warning: the network {said}" in header
    base = ["compare", "--scenarios", "nominal", "--controllers", "afsmc", "--no-bound",
            "--no-rrd", "--duration", "0.05", "--quiet", "--weights", str(partial)]  # fmt: skip
    code = cli.main([*base, "--out-dir", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code != 0 and not (tmp_path / "c").exists()
    assert err.count("\n") == 1 and said in err and "--allow-partial-weights" in err
    assert cli.main([*base, "--out-dir", str(tmp_path / "c"), "--allow-partial-weights"]) == 0
    out = capsys.readouterr().out
    assert f"warning: the network {said}" in out.splitlines()[0]
    # The report names the network and what it is.
    assert said in (tmp_path / "c" / "report.md").read_text()
    # sweep, whose statistics are judged as compare's are, refuses them too.
    sweep = ["sweep", "--n", "2", "--controllers", "afsmc", "--duration", "0.05", "--quiet",
             "--weights", str(partial), "--out", str(tmp_path / "s.jsonl")]  # fmt: skip
    assert cli.main(sweep) != 0
    assert "--allow-partial-weights" in capsys.readouterr().err
    assert not (tmp_path / "s.jsonl").exists()
    assert cli.main([*sweep, "--allow-partial-weights"]) == 0
    assert said in capsys.readouterr().out.splitlines()[0]


def test_the_refusal_of_another_arm_s_network_says_how_to_identify_this_one(tmp_path):
    from arm_control.errors import WeightsError
    from arm_control.identification import weights as weights_mod
    from arm_control.scenario import spec as spec_mod

    text = (MODELS_DIR / "arm.xml").read_text().replace('mass="2"', 'mass="3"')
    (tmp_path / "arm.xml").write_text(text)
    (tmp_path / "scene.xml").write_text((MODELS_DIR / "scene.xml").read_text())
    (tmp_path / "s.toml").write_text('[plant]\nmodel = "scene.xml"\n')
    sc = spec_mod.load(tmp_path / "s.toml")
    with pytest.raises(WeightsError, match=r"run `arm-control identify .*--force-weights"):
        weights_mod.load_estimator(weights_mod.default_path(spec_mod.load()), sc)


@pytest.mark.parametrize("toml", [None, "two_link.toml", "seven_link.toml"])
def test_the_shipped_networks_fit_their_arms(toml):
    from arm_control.identification import weights as weights_mod
    from arm_control.resources import SCENARIOS_DIR
    from arm_control.scenario import spec as spec_mod

    sc = spec_mod.load(SCENARIOS_DIR / toml if toml else None)
    meta = weights_mod.metadata(weights_mod.default_path(sc))
    assert weights_mod.poor_reason(meta, sc) is None


def _poor_copy(tmp_path, nmse=None, level=None):
    from arm_control.identification import weights as weights_mod
    from arm_control.scenario import spec as spec_mod

    sc = spec_mod.load()
    net, meta = weights_mod.read(weights_mod.default_path(sc))
    if nmse is not None:
        meta["metrics"]["nmse_heldout"] = nmse
    if level is not None:
        meta["metrics"]["umax_hat"] = level
    out = tmp_path / "poor.safetensors"
    weights_mod.save(out, net, meta)
    return sc, out


@pytest.mark.parametrize(
    ("nmse", "level", "needles"),
    [
        (0.84, None, ["held-out NMSE 0.84 at shoulder"]),
        (None, 2.4, ["learned torque limit of 2.4 N m at shoulder, not 11"]),
        (0.9, 48.6, ["NMSE 0.9", "48.6 N m"]),
        (0.19, 9.0, None),  # within both thresholds: 0.2 and 20% of 11 N m
    ],
)
def test_a_network_that_fits_its_arm_poorly_is_named_and_refused_by_compare(
    tmp_path, capsys, nmse, level, needles
):
    from arm_control.cli import main as cli
    from arm_control.identification import weights as weights_mod

    sc, path = _poor_copy(tmp_path, nmse, level)
    why = weights_mod.poor_reason(weights_mod.metadata(path), sc)
    if needles is None:
        assert why is None
        return
    assert why is not None and all(n in why for n in needles), why
    argv = ["compare", "--scenarios", "nominal", "--controllers", "pd,afsmc", "--no-bound",
            "--duration", "0.05", "--quiet", "--no-rrd", "--weights", str(path),
            "--out-dir", str(tmp_path / "c")]  # fmt: skip
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--allow-poor-weights" in err and needles[0] in err
    assert not (tmp_path / "c").exists()
    assert cli.main([*argv, "--allow-poor-weights"]) == 0
    out = capsys.readouterr().out
    assert "warning: the network fits the arm poorly" in out.splitlines()[0]


def test_the_api_warns_of_interrupted_weights_and_its_compare_refuses_them(tmp_path):
    from arm_control import api

    partial = _interrupted_copy(tmp_path)
    sc = api.load_scenario(duration=0.05)
    with pytest.warns(weights.WeightsWarning, match="interrupted at generation 697 of 3000"):
        api.run(sc, "afsmc", weights=partial)
    with pytest.raises(WeightsError, match="--allow-partial-weights"):
        api.compare(sc, ["afsmc"], scenarios=["nominal"], weights=partial, bound=False)
    cmp = api.compare(
        sc, ["afsmc"], scenarios=["nominal"], weights=partial, bound=False,
        allow_partial_weights=True,
    )  # fmt: skip
    assert "697 of 3000" in cmp.result["models_partial"]
