"""Around a run: the run directory's checks, lock and timing file (:mod:`~jaxuw.run.rundir`), atomic
writes (:mod:`~jaxuw.run.io`), multi-process start-up and broadcasts (:mod:`~jaxuw.run.distributed`),
JAX's persistent compilation cache (:mod:`~jaxuw.run.compile_cache`) and the XLA options a jaxuw
process sets for itself (:mod:`~jaxuw.run.xla_setup`). No physics here."""
