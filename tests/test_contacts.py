"""Which bodies can touch (`plant.contacts`), against the contacts MuJoCo itself makes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from arm_control.cli import main as cli
from arm_control.errors import ModelError
from arm_control.plant import contacts
from arm_control.plant.rigid_body import hinge_tree
from arm_control.resources import MODELS_DIR

TWO = """
<mujoco model="touching">
  <option timestep="0.001">{flags}</option>
  <worldbody>
    <geom name="floor" type="plane" size="3 3 0.1" contype="{floor}" conaffinity="{floor}"/>
    <body name="upper" pos="0 0 0.5">
      <joint name="shoulder" type="hinge" axis="0 1 0" damping="1"/>
      <geom name="g_upper" type="capsule" fromto="0 0 0 0.4 0 0" size="0.04" mass="1"
            contype="{arm}" conaffinity="{arm}"/>
      <body name="lower" pos="0.4 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" damping="1"/>
        <geom name="g_lower" type="capsule" fromto="0 0 0 0.4 0 0" size="0.04" mass="1"
              contype="{arm}" conaffinity="{arm}"/>
      </body>
    </body>
  </worldbody>
  {contact}
  <actuator>
    <motor name="m1" joint="shoulder" ctrlrange="-10 10"/>
    <motor name="m2" joint="elbow" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
"""


def _model(floor=1, arm=1, flags="", contact=""):
    return mujoco.MjModel.from_xml_string(
        TWO.format(floor=floor, arm=arm, flags=flags, contact=contact)
    )


@pytest.mark.parametrize(
    ("kw", "pairs"),
    [
        ({}, (("world", "upper"), ("world", "lower"))),  # the parent filter spares upper-lower
        ({"arm": 0}, ()),
        ({"floor": 0}, ()),
        ({"flags": '<flag contact="disable"/>'}, ()),
        ({"flags": '<flag filterparent="disable"/>'},
         (("world", "upper"), ("world", "lower"), ("upper", "lower"))),
        ({"contact": '<contact><exclude body1="world" body2="lower"/></contact>'},
         (("world", "upper"),)),
        ({"arm": 0, "contact": '<contact><pair geom1="g_lower" geom2="floor"/></contact>'},
         (("world", "lower"),)),
    ],
)  # fmt: skip
def test_the_pairs_that_can_collide_follow_mujoco_s_filter(kw, pairs):
    assert set(contacts.colliding(_model(**kw)).pairs) == set(pairs)


@pytest.mark.parametrize("seed", range(3))
def test_every_contact_mujoco_makes_is_a_pair_found_beforehand(seed):
    # MuJoCo's own contacts at random poses, some with the arm through the floor: each is
    # between bodies `colliding` named.
    for kw in ({}, {"flags": '<flag filterparent="disable"/>'}):
        m = _model(**kw)
        d = mujoco.MjData(m)
        names = {tuple(sorted(p)) for p in contacts.colliding(m).pairs}
        seen = set()
        for q in np.random.default_rng(seed).uniform(-3, 3, (200, 2)):
            d.qpos[:] = q
            mujoco.mj_forward(m, d)
            for c in d.contact[: d.ncon]:
                b = sorted(contacts._body_name(m, int(m.geom_bodyid[g])) for g in c.geom)
                seen.add(tuple(b))
        assert seen and seen <= names, (seen, names)


def test_the_limit_refuses_contacts_naming_the_bodies_and_the_fix():
    with pytest.raises(ModelError, match=r"bodies 'world' and 'upper'.*contype=\"0\""):
        hinge_tree(_model())
    hinge_tree(_model(arm=0))  # without contacts it is an arm the limit takes


def test_every_command_s_first_line_warns_of_contacts(tmp_path, capsys):
    text = (
        (MODELS_DIR / "scene.xml")
        .read_text()
        .replace(
            'name="floor" type="plane" size="3 3 0.05" material="grid" contype="0" conaffinity="0"',
            'name="floor" type="plane" size="3 3 0.05" material="grid" contype="1" conaffinity="1"',
        )
    )
    arm = (
        (MODELS_DIR / "arm.xml")
        .read_text()
        .replace('contype="0" conaffinity="0" rgba="0.85', 'contype="1" conaffinity="1" rgba="0.85')
    )
    (tmp_path / "scene.xml").write_text(text)
    (tmp_path / "arm.xml").write_text(arm)
    (tmp_path / "s.toml").write_text('[plant]\nmodel = "scene.xml"\n')
    code = cli.main(["simulate", "--scenario", str(tmp_path / "s.toml"), "--controller", "pd",
                     "--duration", "0.05"])  # fmt: skip
    out, _ = capsys.readouterr()
    first = out.splitlines()[0]
    assert code == 0 and "warning: bodies" in first and "'world'" in first, first
    assert 'contype="0"' in first
