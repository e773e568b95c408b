"""Example modgait plugins (see README.md): one of each kind, each a complete plugin object.

* ``optimiser.plugin``: ``example-hill-climber``, a seeded (1, lambda) hill climber;
* ``controller.plugin``: ``example-sine``, one sine per joint with learned amplitude,
  offset and phase;
* ``objective.plugin``: ``example-distance-minus-energy``, distance minus a weight times
  the joints' work.
"""
