"""What the device can render: the stability and passivity of a sampled virtual wall (issue 28).

* :mod:`~nhh_pin.analysis.zwidth.one_dof`: the device reduced to one direction, the sampled wall and their
  simulation in sub-steps (the contact with a hand, the energy a velocity source puts in);
* :mod:`~nhh_pin.analysis.zwidth.theory`: the exact z-domain analysis of the linear sampled loop, Colgate &
  Schenkel's and Abbott & Okamura's passivity conditions;
* :mod:`~nhh_pin.analysis.zwidth.boundaries`: the stability and passivity boundaries found by bisection on the
  simulation, and the table that compares them with the theory;
* :mod:`~nhh_pin.analysis.zwidth.twin_port`: the stiffness cap checked on the full twin, the energy a hand that
  imposes the least-dissipating motion puts into a wall.
"""
