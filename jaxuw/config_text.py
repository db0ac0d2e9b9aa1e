"""The text side of a configuration: TOML in and out, ``--set`` and ``NAME=VALUE`` parsing, waypoint
CSV files, the resume diff, and :class:`ConfigError`. Pure text and dicts: no jaxuw types (the schema,
its rules and validation are :mod:`jaxuw.config`, which re-exports these names)."""

from __future__ import annotations

import math
import os
import tomllib
from typing import Any


class ConfigError(ValueError):
    """A user-facing configuration error: one line naming the field and what is allowed."""


def read_waypoints(path: str, n_links: int | None = None):
    """Waypoints from a CSV file: columns t, phi1 … phin (rad), one row per waypoint, t strictly
    increasing; blank lines and ``#`` comments are skipped, and a first line starting with ``t`` is a
    header. Returns (t, phi) as tuples; any problem is one ConfigError line naming file and line."""
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        raise ConfigError(f"task.waypoints: no such file {path!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(
            f"task.waypoints: cannot read {path!r}: {getattr(exc, 'strerror', None) or exc}"
        ) from None
    rows, width = [], None
    for no, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].strip()
        if not text or (not rows and width is None and text.lower().startswith("t")):
            continue
        cells = [c.strip() for c in text.split(",")]
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            bad = next(c for c in cells if not _is_float(c))
            raise ConfigError(f"{path}:{no}: not a number: {bad!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise ConfigError(f"{path}:{no}: must be finite numbers")
        width = width or len(vals)
        want = (n_links + 1) if n_links else width
        if len(vals) != want or len(vals) < 2:
            raise ConfigError(
                f"{path}:{no}: expected {want} columns (t, phi1 … phi{want - 1}), got {len(vals)}"
            )
        if rows and vals[0] <= rows[-1][0]:
            raise ConfigError(
                f"{path}:{no}: t must be strictly increasing (t = {vals[0]:g} after {rows[-1][0]:g})"
            )
        rows.append(vals)
    if len(rows) < 2:
        raise ConfigError(f"{path}: needs at least 2 waypoints (got {len(rows)})")
    return tuple(r[0] for r in rows), tuple(tuple(r[1:]) for r in rows)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_assignments(text: str, what: str) -> dict[str, float]:
    """Parse ``"K1=1,K2=19"`` into ``{"K1": 1.0, "K2": 19.0}`` (numbers only)."""
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        if "=" not in part:
            raise ConfigError(f"{what}: expected NAME=VALUE pairs separated by commas (got {part!r})")
        k, v = (s.strip() for s in part.split("=", 1))
        try:
            out[k] = float(v)
        except ValueError:
            raise ConfigError(f"{what}.{k}: must be a number (got {v!r})") from None
    return out


# ------------------------------------------------------------------------------------ TOML
def load_toml(path: str, what: str = "--config") -> dict[str, Any]:
    """Read a TOML file; a syntax error becomes one line with the line and column."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
        task = data.get("task")
        if isinstance(task, dict) and isinstance(task.get("waypoints"), str):  # relative to this file
            task["waypoints"] = os.path.join(os.path.dirname(os.path.abspath(path)), task["waypoints"])
        return data
    except FileNotFoundError:
        raise ConfigError(f"{what}: no such file {path!r}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: invalid TOML: not UTF-8 text") from None
    except OSError as exc:
        raise ConfigError(f"{what}: cannot read {path!r}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        if "end of document" in msg:  # tomllib gives no line there: the end is the last line
            with open(path, encoding="utf-8", errors="replace") as fh:
                lines = fh.read().split("\n")
            while len(lines) > 1 and not lines[-1].strip():
                lines.pop()
            msg = msg.replace("end of document", f"line {len(lines)}, column {len(lines[-1]) + 1}")
        raise ConfigError(f"{path}: invalid TOML: {msg}") from None


def apply_set(data: dict[str, Any], assignment: str) -> None:
    """Apply ``section.key=value`` (``--set``) to nested dicts; the value is read as TOML."""
    if "=" not in assignment:
        raise ConfigError(f"--set: expected section.key=value (got {assignment!r})")
    key, raw = (s.strip() for s in assignment.split("=", 1))
    parts = key.split(".")
    if len(parts) < 2 or not all(parts):
        raise ConfigError(f"--set: expected section.key=value (got {assignment!r})")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word, e.g. controller.do_error=drag
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ConfigError(f"--set: {key}: {p} is not a table")
    node[parts[-1]] = value


def toml_value(v) -> str:
    """One TOML value (bool, string, float with inf/nan, list) as text."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf") if not math.isnan(v) else "nan"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return str(v)


def dumps_toml(d: dict[str, Any]) -> str:
    """Write nested dicts of scalars and lists as TOML (round-trips through :func:`tomllib.loads`)."""
    lines = []

    def table(prefix, tab):
        scalars = {k: v for k, v in tab.items() if not isinstance(v, dict)}
        if prefix:
            lines.append(f"[{prefix}]")
        lines.extend(f"{k} = {toml_value(v)}" for k, v in scalars.items())
        lines.append("")
        for k, v in tab.items():
            if isinstance(v, dict):
                table(f"{prefix}.{k}" if prefix else k, v)

    table("", d)
    return "\n".join(lines).lstrip("\n")


def config_diff(a: dict[str, Any], b: dict[str, Any], prefix: str = ""):
    """Dotted keys whose values differ between two nested dicts (for refusing a resume)."""
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        key = f"{prefix}{k}"
        if isinstance(va, dict) and isinstance(vb, dict):
            out += config_diff(va, vb, key + ".")
        elif va != vb:
            out.append(f"{key} ({va!r} vs {vb!r})")
    return out
