"""The plant: the 2-link closed form (:mod:`jaxuw.model.plant`, paper eqs. 1–6, 29–39), the generic
n-link model (:mod:`jaxuw.model.nlink`) and the task (:mod:`jaxuw.model.task`: desired trajectory,
initial condition). Pure single-instance JAX functions of the parameter pytrees of :mod:`jaxuw.params`.

Layer: imports only :mod:`jaxuw.params` (and each other); nothing here knows of control, simulation,
tuning or files (``tests/test_layout.py``)."""
