"""The configuration schema: one entry per field, from which everything else about the field is derived.

Each field of a parameter type (:mod:`jaxuw.config.params`, :mod:`jaxuw.config.settings`) is declared with
:func:`param`, which keeps in the field's metadata a :class:`Spec`: the field's unit and one-line
meaning, its allowed values (``choices``) or its rule (``check`` with the ``allowed`` text that an
error prints), whether it is static, and its role in the fused step. From these entries:

* :func:`register` registers the type as a pytree, the static fields as ``jit``'s meta fields;
* :func:`static_fields` names them (the compiled program's key; :func:`jaxuw.sim.simulate.as_arrays`
  leaves them as they are);
* :func:`jaxuw.config.validate` checks every value against its field's ``choices`` or ``check``;
* :func:`jaxuw.config.reference.reference_markdown` writes the configuration reference;
* :data:`jaxuw.sim.kernel.FUSED_FIELDS` reads each field's ``fused`` role.

Adding a field is one edit: the field with its :func:`param` (``tests/test_config_reference.py``
adds one and finds it in each of these).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax

#: A field's role in the fused step (:mod:`jaxuw.sim.kernel`): every value works (``SUPPORTED``), the
#: field shapes the grid, the run or the machine rather than a step (``NOT_IN_THE_STEP``), or a tuple of
#: the values the fused step needs (with another value the rollout takes the generic step).
SUPPORTED, NOT_IN_THE_STEP = "supported", "not in the step"

_KEY = "jaxuw"


@dataclasses.dataclass(frozen=True)
class Spec:
    """What jaxuw knows about one configuration field.

    doc      its meaning, one line (the configuration reference's "meaning" column)
    unit     its unit ("" for none)
    choices  the allowed strings of a choice field
    check    ``check(value) -> bool`` for each number (each entry of a list); ``None``: no rule of its own (a
             file's numbers must be finite: :func:`jaxuw.config.core.from_dict`)
    allowed  the allowed range in words, as errors and the reference print it (needed with ``check``)
    static   whether the value fixes code paths or shapes (``jit``'s meta field) rather than being traced
    fused    its role in the fused step: :data:`SUPPORTED`, :data:`NOT_IN_THE_STEP` or the values it needs
    table    the TOML table that holds the key when it is not the type's own (``"fitness"``)
    key      ``False`` for a field that is no key of its table (a nested table, or derived)
    parse    ``parse(field, value) -> value`` for a field whose file form is no number, string or list (a
             table: ``fitness.terms``), raising a one-line error; ``dump`` gives its file form back
    """

    doc: str = ""
    unit: str = ""
    choices: tuple[str, ...] | None = None
    check: Callable[[Any], bool] | None = None
    allowed: str = ""
    static: bool = False
    fused: str | tuple = SUPPORTED
    table: str | None = None
    key: bool = True
    parse: Callable[[str, Any], Any] | None = None
    dump: Callable[[Any], Any] | None = None

    def __post_init__(self):
        if self.check is not None and not self.allowed:
            raise ValueError("a field with a check needs its allowed range in words")
        if self.key and not self.doc:
            raise ValueError("a configuration key needs its meaning")


def param(default: Any = dataclasses.MISSING, *, factory: Any = dataclasses.MISSING, **spec) -> Any:
    """A dataclass field with its :class:`Spec` (keywords as :class:`Spec`'s fields)."""
    return dataclasses.field(default=default, default_factory=factory, metadata={_KEY: Spec(**spec)})


def spec_of(field: dataclasses.Field) -> Spec:
    """The :class:`Spec` of a field declared with :func:`param` (an empty one otherwise)."""
    return field.metadata.get(_KEY, Spec(key=False))


def specs(cls) -> dict[str, Spec]:
    """Every field of a parameter type with its :class:`Spec`, in declaration order."""
    return {f.name: spec_of(f) for f in dataclasses.fields(cls)}


def static_fields(cls) -> tuple[str, ...]:
    """The static fields of a parameter type (``jit``'s meta fields)."""
    return tuple(n for n, s in specs(cls).items() if s.static)


def register(cls):
    """Register a frozen dataclass as a pytree: its static fields are meta fields, the rest leaves."""
    meta = static_fields(cls)
    data = [n for n in specs(cls) if n not in meta]
    return jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=list(meta))


def fused_roles(cls) -> dict[str, str | tuple]:
    """Each field's role in the fused step (:data:`SUPPORTED`, :data:`NOT_IN_THE_STEP` or the values)."""
    return {n: s.fused for n, s in specs(cls).items()}
