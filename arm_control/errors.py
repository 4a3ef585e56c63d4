"""Exceptions of arm_control: every error a user can cause is one of these."""


class ArmControlError(Exception):
    """Base class of every error arm_control raises on purpose."""


class ScenarioError(ArmControlError, ValueError):
    """A scenario file or value is wrong: the message names the file, key and value."""


class ModelError(ArmControlError):
    """An MJCF file is missing, broken, or lacks what the arm needs."""


class WeightsError(ArmControlError):
    """A weights file is corrupt, has the wrong shapes, or belongs to another arm."""


class OptionError(ArmControlError, ValueError):
    """An option given to a command or an optimiser is out of range."""
