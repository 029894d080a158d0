"""The recovery runtime: torch-free decisions from perception outputs (SPEC §1, §3–§5).

compensation → stability filter → grasp/slip monitors → the cycle controller, and a
simulator that drives the real controller with simulated robot, world and classifiers.
Models plug in through small callables (``perception.Perception``); nothing here imports torch.
"""

from harvest.runtime.clock import ManualClock, SystemClock
from harvest.runtime.compensation import Compensation, compensate, error_stats, round_half_up
from harvest.runtime.controller import STAGES, ControllerSettings, CycleController, CycleRecord, Robot
from harvest.runtime.monitors import GraspMonitor, SlipMonitor
from harvest.runtime.perception import Perception, Reading
from harvest.runtime.stability import StabilityFilter

__all__ = [
    "Compensation", "ControllerSettings", "CycleController", "CycleRecord", "GraspMonitor", "ManualClock",
    "Perception", "Reading", "Robot", "STAGES", "SlipMonitor", "StabilityFilter", "SystemClock",
    "compensate", "error_stats", "round_half_up",
]
