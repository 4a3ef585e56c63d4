"""A scenario's plant: the MJCF arm, or the analytic arm of its constants, with the
scenario's mass and damping scales applied."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from arm_control.errors import ModelError
from arm_control.plant.analytic import AnalyticArm
from arm_control.plant.mujoco_arm import MujocoArm, single_hinge_message
from arm_control.scenario.resolved import hashable

if TYPE_CHECKING:
    from arm_control.scenario.spec import Scenario

Plant = MujocoArm | AnalyticArm


def make_plant(scenario: Scenario) -> Plant:
    """The plant a scenario names, with its mass and damping scales applied.

    The analytic plants take the arm's constants from the scenario's MJCF, so that both
    plants describe one arm.
    """
    spec = scenario.plant
    arm = MujocoArm(scenario.model_path, umax=hashable(spec.umax), timestep=spec.timestep)
    if arm.n_joints > 1:
        if spec.kind != "mujoco":
            raise ModelError(
                single_hinge_message(f"[plant] kind = {spec.kind!r}", arm.path, arm.n_joints)
            )
        if spec.mass_scale != 1.0:
            arm.set_link_mass_scales(np.full(arm.n_joints, spec.mass_scale))
        if spec.damping_scale != 1.0:
            arm.model.dof_damping[arm.dofs] *= spec.damping_scale
        return arm
    true = arm.nominal.scaled(spec.mass_scale, spec.damping_scale)
    if spec.kind == "mujoco":
        if (spec.mass_scale, spec.damping_scale) != (1.0, 1.0):
            arm.set_params(true)
        return arm
    gain = "paper" if spec.kind == "analytic-paper-gain" else "physical"
    plant = AnalyticArm(arm.nominal, gain=gain, timestep=arm.timestep)
    plant.set_params(true)
    return plant


def plant_gain(scenario: Scenario) -> str:
    """The input gain of the scenario's plant: "paper" for analytic-paper-gain, else "physical"."""
    return "paper" if scenario.plant.kind == "analytic-paper-gain" else "physical"
