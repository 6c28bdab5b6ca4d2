"""Generic closed chains on Pinocchio: closures, per-configuration state, assembly, dynamics, simulation.

Nothing here knows the nHH: any Pinocchio tree model plus a list of :class:`Closure` works
(the tests use a planar four-bar and open chains of ``example-robot-data``).
"""

from .assembly import Assembler
from .closures import CLOSURE_KINDS, ChainCounters, ClosedChain, Closure, ClosureKind, frame_id, joint_id
from .dynamics import ClosedChainDynamics, DynamicsSettings
from .simulation import SimulationResult, TorqueFunction, simulate
from .state import ChainState

__all__ = [
    "CLOSURE_KINDS", "Assembler", "ChainCounters", "ChainState", "ClosedChain", "ClosedChainDynamics", "Closure",
    "ClosureKind", "DynamicsSettings", "SimulationResult", "TorqueFunction", "frame_id", "joint_id", "simulate",
]
