"""The plant and the task. :mod:`jaxuw.model.plant` (eq. 4, the current, the drag) with the arm model
chosen once by :func:`jaxuw.model.plant.arm`: the two-link closed form :mod:`jaxuw.model.two_link`
(eqs. 30, 31, in scalar form) or the n-link Lagrangian model :mod:`jaxuw.model.nlink`; the link
properties and the Morison force :mod:`jaxuw.model.links` (eqs. 1, 3, 29); the task
:mod:`jaxuw.model.task` (desired trajectory, initial condition); the elementary functions
:mod:`jaxuw.model.numerics` (the one polynomial sin/cos). Pure single-instance JAX functions of the
parameter pytrees of :mod:`jaxuw.config.params`.

Layer: imports only :mod:`jaxuw.config.params` (and each other); nothing here knows of control, simulation,
tuning or files (``tests/test_layout.py``)."""
