"""The configuration: its schema, its parameter types, its dict and text forms and its validation.

One package, one job per module: :mod:`~jaxuw.config.schema` (one entry per field, from which the
rest is derived), the parameter types (:mod:`~jaxuw.config.params`: plant, task, gains;
:mod:`~jaxuw.config.controller`; :mod:`~jaxuw.config.sim`; :mod:`~jaxuw.config.settings`: the tuners'),
:mod:`~jaxuw.config.core` (:class:`Config` and its dicts), :mod:`~jaxuw.config.checks` (validation),
:mod:`~jaxuw.config.rules` (the sampled loop's rules and how a result names the loop),
:mod:`~jaxuw.config.text` (TOML, ``--set``, waypoint files) and :mod:`~jaxuw.config.reference` (the
generated configuration reference).

A :class:`Config` gathers every parameter object. It maps one-to-one onto a TOML file::

    [plant]            m_dry, length, radius, rho, g, cd, ca, inertia_factor, net_weight, drag_area,
                       drag_model, strip_points, model
    [plant.current]    base, step, step_time, steepness, direction, oscillation_amplitude, …
    [task]             amplitude, frequency, phase, offset, phi0, dphi0, duration, eval_window,
                       trajectory, waypoints (a CSV file) or waypoint_t, waypoint_phi
    [controller]       kind, n_nodes, centres, centre_low, centre_high, centre_seed, do_error, mc_*, cc_*,
                       rate_hz, delay_samples
    [actuators]        tau_max                                  (controller.actuators)
    [sensors]          position_noise, velocity_noise, encoder_counts, seed   (controller.sensors)
    [fitness]          effort_weight, terms                     (task.effort_weight, task.terms)
    [sim]              dt, integrator, policy, window_dt, window_integrator, coarse_dt, coarse_integrator, …
    [gains]            K1, K2, psi, gamma1, gamma2, mu, B      (what ``simulate`` runs)
    [pd_gains]         Kp, Kv
    [ga]               population, generations, mutation, crossover, tournament, bits, gamma_scale,
                       elitism, seed
    [ga.genes.NAME]    low, high, scale, bits                   (per-gain search ranges)

:func:`validate` runs once, before anything is traced, and raises :class:`ConfigError` with one line
naming the field and the allowed range.
"""

from jaxuw.config.checks import is_validated, validate
from jaxuw.config.core import (
    FITNESS_FIELDS,
    HOMES,
    SECTIONS,
    TYPES,
    Config,
    from_dict,
    parse_gains,
    parse_pd_gains,
    to_dict,
)
from jaxuw.config.params import Current
from jaxuw.config.text import ConfigError

__all__ = [
    "Config",
    "ConfigError",
    "Current",
    "FITNESS_FIELDS",
    "HOMES",
    "SECTIONS",
    "TYPES",
    "from_dict",
    "to_dict",
    "validate",
    "is_validated",
    "parse_gains",
    "parse_pd_gains",
]
