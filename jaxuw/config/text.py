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
    """Waypoints from a CSV file: an optional header ``t, phi1, …, phin``, then one row per waypoint,
    t (s) strictly increasing and one angle (rad) per joint; blank lines and ``#`` comments are
    skipped, and a first line whose first cell is not a number is the header. With ``n_links`` the
    file must have exactly that many angle columns. Returns (t, phi) as tuples; any problem is one
    ConfigError line naming the file, the line and, where one cell is at fault, its column."""
    try:
        with open(path, encoding="utf-8-sig") as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        raise ConfigError(f"task.waypoints: no such file {path!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(
            f"task.waypoints: cannot read {path!r}: {getattr(exc, 'strerror', None) or exc}"
        ) from None

    def fail(no, what):
        raise ConfigError(f"{path} line {no}: {what}")

    def columns(n):
        return ["t", *(f"phi{j}" for j in range(1, n + 1))]

    def header_rule(n):
        return f"header must be {', '.join(columns(n))}" + ("" if n_links else "[, …]")

    rows, names, last_no = [], None, 0
    for no, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        cells = [c.strip() for c in text.split(",")]
        if len(cells) == 1 and ";" in text:
            fail(no, "no commas: the cells of a line are separated by commas")
        if names is None and not rows and cells[0] and not _is_float(cells[0]):  # the header
            n = n_links or max(len(cells) - 1, 1)
            for i, want in enumerate(columns(n)):
                if i >= len(cells):
                    fail(no, f"missing column {want!r} ({header_rule(n)})")
                if cells[i].lower() != want:
                    fail(no, f"column {i + 1} is {cells[i]!r}, expected {want!r} ({header_rule(n)})")
            if len(cells) > n + 1:
                fail(no, f"unexpected column {cells[n + 1]!r} for a {n}-link arm ({header_rule(n)})")
            names = columns(n)
            continue
        names = names or columns(n_links or max(len(cells) - 1, 1))
        if len(cells) != len(names):
            fail(
                no, f"{len(cells)} cell{'s' * (len(cells) != 1)}, expected {len(names)} ({', '.join(names)})"
            )
        vals = []
        for i, c in enumerate(cells):
            if not _is_float(c):
                fail(no, f"column {i + 1} ({names[i]}): " + ("empty" if not c else f"not a number: {c!r}"))
            vals.append(float(c))
            if not math.isfinite(vals[-1]):
                fail(no, f"column {i + 1} ({names[i]}): must be a finite number (got {c!r})")
        if rows and vals[0] <= rows[-1][0]:
            fail(
                no,
                f"column 1 (t): must be strictly increasing (t = {vals[0]:g} after t = {rows[-1][0]:g} "
                f"on line {last_no})",
            )
        rows.append(vals)
        last_no = no
    if not rows:
        what = "no waypoints" if any(line.strip() for line in lines) else "empty file"
        want = ", ".join(names or columns(n_links or 1)) + ("" if names or n_links else ", …")
        raise ConfigError(f"{path}: {what}: needs at least 2 waypoints, one line each of {want}")
    if len(rows) < 2:
        fail(last_no, "the only waypoint: the file needs at least 2")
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
