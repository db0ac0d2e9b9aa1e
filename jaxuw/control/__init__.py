"""The adaptive RBF-NN controller with its disturbance observer (:mod:`jaxuw.control.controller`,
paper eqs. 7–22) and the PD baseline. Layer: imports :mod:`jaxuw.config.params` and :mod:`jaxuw.model`."""
