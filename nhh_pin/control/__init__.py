"""The real-time control path: wrench rendering, the safety layer, the haptic loop, environments."""

from .environments import Environment, HandleState, Spring, VirtualTrocar, VirtualWall, ViscousField
from .filters import LowPassFilter
from .loop import STAGES, HapticLoop
from .qp import BoxLeastSquares, QPResult, QPStatus
from .safety import FAULT_KINDS, Event, FaultKind, FaultMode, SafetySettings, limit_wrench
from .wrench import (
    RenderCommand,
    RenderStatus,
    WrenchBudget,
    WrenchRenderer,
    WrenchResult,
    solve_wrench,
    torques_for_wrench,
    uniform_scaling,
)

__all__ = [
    "FAULT_KINDS", "STAGES", "BoxLeastSquares", "Environment", "Event", "FaultKind", "FaultMode", "HandleState",
    "HapticLoop", "LowPassFilter", "QPResult", "QPStatus", "RenderCommand", "RenderStatus", "SafetySettings", "Spring",
    "VirtualTrocar", "VirtualWall", "ViscousField", "WrenchBudget", "WrenchRenderer", "WrenchResult", "limit_wrench",
    "solve_wrench", "torques_for_wrench", "uniform_scaling",
]
