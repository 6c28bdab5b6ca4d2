"""Generic closed chains on Pinocchio: closures, per-configuration state, assembly, dynamics, simulation.

Nothing here knows the nHH: any Pinocchio tree model plus a list of :class:`Closure` works
(the tests use a planar four-bar and open chains of ``example-robot-data``).
"""

from .assembly import Assembler
from .closures import CLOSURE_KINDS, ChainCounters, ClosedChain, Closure, ClosureKind, frame_id, joint_id
from .dynamics import ClosedChainDynamics, DynamicsSettings
from .simulation import Integrator, SimulationResult, TorqueFunction, check_initial_state, simulate
from .state import ChainState

__all__ = [
    "Assembler", "CLOSURE_KINDS", "ChainCounters", "ChainState", "ClosedChain", "ClosedChainDynamics", "Closure",
    "ClosureKind", "DynamicsSettings", "Integrator", "SimulationResult", "TorqueFunction", "check_initial_state",
    "frame_id", "joint_id", "simulate",
]
