"""Optional dependencies: each feature that needs one asks for it here and gets one line naming the
extra that installs it (``pip install 'jaxuw[tuners]'``, ``'jaxuw[plots]'``, …) instead of a traceback."""

from __future__ import annotations

import importlib

from jaxuw.config import ConfigError

#: module -> the jaxuw extra that installs it
EXTRAS = {"optax": "tuners", "matplotlib": "plots", "diffrax": "paper", "scipy": "bench"}


def require(module: str, what: str):
    """Import ``module``, or raise one ConfigError line: ``what`` needs it, and which extra installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        extra = EXTRAS.get(module)
        how = f"pip install 'jaxuw[{extra}]' (or pip install {module})" if extra else f"pip install {module}"
        raise ConfigError(f"{what}: needs the {module} package: {how}") from None
