"""arm_control: adaptive neural-network sliding mode control with input saturation on MuJoCo."""

from .errors import ArmControlError, ModelError, ScenarioError, WeightsError
from .estimators import Estimator, ModelEstimator
from .laws import AFSMC, PD, SMC, AFSMCGains, Law, Oracle, PDGains, SMCGains
from .loop import Trace, control_callback, simulate
from .params import ArmParams
from .plant import AnalyticArm, MujocoArm, make_plant
from .plots import plot_error_overlay, plot_run
from .recording import read_rrd, write_rrd
from .scenario import Scenario
from .scenario import load as load_scenario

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
