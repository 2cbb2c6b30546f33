"""The simulated side of adaptive-hri: a simulated Pepper and the simulated user behind it.

* :mod:`simulator.user` - the :class:`~simulator.user.SimulatedUser` interface.
* generator, personas, expert system and dataset generation (the paper's section 4.1).
"""
