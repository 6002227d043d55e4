"""Baseline controllers from the literature, implemented from their papers, selectable as agent
modes for comparison only (issue 8):

* :mod:`~agent.control.baselines.robotarium` — decentralized safety barrier certificates over the
  single-integrator velocity of a point ahead of the robot (Wang, Ames & Egerstedt, IEEE T-RO
  2017, in the per-robot form the Robotarium runs);
* :mod:`~agent.control.baselines.orca` — optimal reciprocal collision avoidance (van den Berg,
  Guy, Lin & Manocha, ISRR 2011) with its 2-D and fallback 3-D linear programs;
* :mod:`~agent.control.baselines.unicycle` — what both share: the near-identity map between the
  unicycle and the single integrator at the projected point, the velocities that map can realize
  within one tick, the go-to-goal nominal, and the neighbour record.

Pure math: no I/O, no clock (the QP wrapper times its own call), no Zenoh.
"""
