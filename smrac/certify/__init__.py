"""The certified controller's certificate, in one place (docs/safety.md):

- :mod:`.partition`: the switching surface's certificate (the partition, its invariant set, the sampled loop);
- :mod:`.tracking`: how far the end-effector can be from x_r and whether the actuators can follow, by one fixed
  point over an arm's bounds (:class:`~smrac.certify.tracking.ArmBounds`);
- :mod:`.two_link` and :mod:`.chain`: those bounds, the two-link's closed forms and a chain's samples;
- :mod:`.verdict`: whether the whole certificate holds at a configuration (a sweep's column);
- :mod:`.report`: what it guarantees and under which assumptions (``smrac certify``).

The controller that runs it, its plan and the braking filter's walls are :mod:`smrac.controllers` and
:mod:`smrac.brake`. Importing this package imports none of its modules.
"""
