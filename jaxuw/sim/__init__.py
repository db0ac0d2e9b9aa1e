"""Simulation: the closed loop (:mod:`~jaxuw.sim.closed_loop`), the one rollout loop of both clocks
(:mod:`~jaxuw.sim.loop`, what it observes and reports: :mod:`~jaxuw.sim.metrics`), the sampled loop
(:mod:`~jaxuw.sim.sampled`), Runge–Kutta rollouts (RK4, DP5, SRK4) on the step-size policy's
grid with the fitness (:mod:`~jaxuw.sim.rollout`, the fused 2-link step :mod:`~jaxuw.sim.kernel`), the
differentiable surrogate (:mod:`~jaxuw.sim.gradient`), ``simulate`` with validation and precision
(:mod:`~jaxuw.sim.simulate`), the one batch evaluator and ``evaluate`` (:mod:`~jaxuw.sim.evaluator`),
scenario sets (:mod:`~jaxuw.sim.scenarios`) and the conditioning measure (:mod:`~jaxuw.sim.conditioning`).

Layer: imports :mod:`jaxuw.config.params`, :mod:`jaxuw.config`, :mod:`jaxuw.run` (the program cache),
:mod:`jaxuw.model` and :mod:`jaxuw.control`; never the tuners, the run directory, the CLI or plotting."""
