"""Offline analyses of the nHH.

Kinematic performance, workspace, synthesis, force capability, the clamped-handle experiments, the SPM
comparison, sweeps, scenarios and figures.

Import the modules you need (``from nhh_pin.analysis.dexterity import cone_map``): some need
the ``analysis`` extra (pymoo for :mod:`~nhh_pin.analysis.synthesis`, matplotlib for
:mod:`~nhh_pin.analysis.figures`).
"""
