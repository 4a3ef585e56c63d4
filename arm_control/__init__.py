"""arm_control: adaptive neural-network sliding mode control with input saturation on MuJoCo."""

from arm_control.closed_loop.core import Trace, control_callback, simulate
from arm_control.control.estimators import Estimator, ModelEstimator
from arm_control.control.laws import AFSMC, PD, SMC, AFSMCGains, Law, Oracle, PDGains, SMCGains
from arm_control.errors import ArmControlError, ModelError, ScenarioError, WeightsError
from arm_control.outputs.plots import plot_error_overlay, plot_run
from arm_control.outputs.recording import read_rrd, write_rrd
from arm_control.plant.mujoco_arm import AnalyticArm, MujocoArm, make_plant
from arm_control.plant.params import ArmParams
from arm_control.scenario.spec import Scenario
from arm_control.scenario.spec import load as load_scenario

__version__ = "0.1.0"

__all__ = [
    "AFSMC",
    "PD",
    "SMC",
    "AFSMCGains",
    "AnalyticArm",
    "ArmControlError",
    "ArmParams",
    "Estimator",
    "Law",
    "ModelError",
    "ModelEstimator",
    "MujocoArm",
    "Oracle",
    "PDGains",
    "SMCGains",
    "Scenario",
    "ScenarioError",
    "Trace",
    "WeightsError",
    "control_callback",
    "load_scenario",
    "make_plant",
    "plot_error_overlay",
    "plot_run",
    "read_rrd",
    "simulate",
    "write_rrd",
]
