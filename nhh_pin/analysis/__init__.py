"""Offline analyses of the nHH.

Kinematic performance, workspace, synthesis, force capability, the clamped-handle experiments, the SPM
comparison, sweeps, scenarios and figures; and the design synthesis with physical guarantees (issue 17,
``docs/synthesis_guarantees.md``): :mod:`~nhh_pin.analysis.candidate`, the vectorised
:mod:`~nhh_pin.analysis.chain_kinematics` and :mod:`~nhh_pin.analysis.mass_model`, the exact
:mod:`~nhh_pin.analysis.zonotope` force, :mod:`~nhh_pin.analysis.performance`,
:mod:`~nhh_pin.analysis.verification`, :mod:`~nhh_pin.analysis.multiobjective` (NSGA-II, Dask),
:mod:`~nhh_pin.analysis.tradeoff` and :mod:`~nhh_pin.analysis.report`.

Import the modules you need (``from nhh_pin.analysis.dexterity import cone_map``): some need
the ``analysis`` extra (pymoo for :mod:`~nhh_pin.analysis.synthesis` and the synthesis with
guarantees, dask for its parallel evaluation, matplotlib for :mod:`~nhh_pin.analysis.figures`).
"""
