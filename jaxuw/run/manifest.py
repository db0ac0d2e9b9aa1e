"""Verified run directories: a manifest of SHA-256 digests, the previous checkpoint kept, and the checks
``jaxuw tune --resume`` and ``jaxuw check`` run before anything in the directory is used.

After every iteration the run writes, each atomically: the new ``checkpoint.npz`` (the previous one
renamed to ``checkpoint.prev.npz`` first), the files derived from it, then ``manifest.json`` with the
digest and size of every kept file. A resume verifies, before it reads anything else:

* ``config.toml``, ``scenarios.toml``: their digests;
* the checkpoint: its digest, and every array read in full (a damaged zip member fails its CRC here,
  not later) with shapes that agree with each other and a configuration that parses;
* the derived files (``history.csv``, ``best.json``, ``population.npz``): their digests (they are
  rewritten from the checkpoint when the run continues).

A newest checkpoint that fails while the previous one passes is set aside as
``checkpoint.npz.damaged`` and the previous one continues the run (one warning line; the GA is
deterministic, so the finished run equals the uninterrupted one). Anything else that fails is one
:class:`~jaxuw.config.text.ConfigError` line naming the file and what is wrong, with the directory
unchanged. A checkpoint newer than the manifest (a run stopped between the two writes) is accepted
when it passes the full read and the manifest vouches for its predecessor.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from typing import NamedTuple

import numpy as np

from jaxuw.config.text import ConfigError
from jaxuw.run.io import atomic_write_bytes, atomic_write_json

MANIFEST = "manifest.json"
CHECKPOINT = "checkpoint.npz"
PREVIOUS = "checkpoint.prev.npz"
#: the files a resume relies on, or that the run derives from its checkpoint
KEPT = ("config.toml", "scenarios.toml", CHECKPOINT, PREVIOUS, "history.csv", "best.json", "population.npz")
DERIVED = ("history.csv", "best.json", "population.npz")


def digest(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_manifest(out: str) -> None:
    """``manifest.json``: the digest and size of every kept file present in ``out`` (atomic)."""
    files = {}
    for name in KEPT:
        path = os.path.join(out, name)
        if os.path.isfile(path):
            files[name] = {"sha256": digest(path), "bytes": os.path.getsize(path)}
    atomic_write_json(os.path.join(out, MANIFEST), {"format": 1, "files": files})


def rotate_checkpoint(out: str) -> None:
    """Keep the current checkpoint as the previous one before a new one is written: a hard link renamed
    into place, so that the current one stays until the new one replaces it (a run stopped at any
    moment has a ``checkpoint.npz``). Where the file system has no hard links the current one is
    renamed, and until the new one is written the newest is the previous one (which a resume takes)."""
    ck = os.path.join(out, CHECKPOINT)
    if not os.path.exists(ck):
        return
    prev, link = os.path.join(out, PREVIOUS), os.path.join(out, f".{PREVIOUS}.link.tmp")
    try:
        if os.path.lexists(link):
            os.unlink(link)
        os.link(ck, link)
        os.replace(link, prev)
    except OSError:
        if os.path.lexists(link):
            os.unlink(link)
        os.replace(ck, prev)


def up_to_date(out: str) -> bool:
    """Whether the manifest lists the checkpoint and every derived file of ``out`` as they are (a run
    stopped between its newest checkpoint and its manifest has derived files to rewrite)."""
    listed = read_manifest(out)
    return all(_state(out, n, listed).status == "verified" for n in (CHECKPOINT, *DERIVED))


def read_manifest(out: str) -> dict[str, dict] | None:
    """The manifest's files (``None`` when the directory has none: a run written without one)."""
    path = os.path.join(out, MANIFEST)
    if not os.path.exists(path):
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
        files = data["files"]
        if not isinstance(files, dict) or not all(
            isinstance(v, dict) and isinstance(v.get("sha256"), str) for v in files.values()
        ):
            raise ValueError("no table of files with their sha256")
        return files
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise ConfigError(
            f"{path}: cannot be read ({type(exc).__name__}: {exc}); the run directory cannot be verified"
        ) from None


def check_checkpoint(path: str) -> int:
    """Read every array of a checkpoint in full and check that they agree; returns its iterations.
    Any problem is one ConfigError line naming the file."""
    if not zipfile.is_zipfile(path):
        raise ConfigError(f"{path}: damaged (not a checkpoint: not a zip archive)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        pops = arrays["populations"]
        n = len(pops)
        if pops.ndim < 2 or n < 1:
            raise ValueError(f"populations of shape {pops.shape}")
        for k in ("n_evaluated", "wall_s", *(k for k in arrays if k.startswith("metric_"))):
            if k in arrays and len(arrays[k]) != n:
                raise ValueError(f"{k} holds {len(arrays[k])} iterations, populations {n}")
        if "n_evaluated" not in arrays:
            raise KeyError("n_evaluated")
        json.loads(str(arrays["config"]))
        return n
    except ConfigError:
        raise
    except Exception as exc:  # a damaged zip, a missing array, an unparsable configuration
        raise ConfigError(f"{path}: damaged ({type(exc).__name__}: {exc})") from None


class Finding(NamedTuple):
    name: str
    status: str  # "verified", "unlisted" (present, not in the manifest), "missing", "damaged", "newer"
    # ("newer": the newest checkpoint, written after the manifest, which lists its predecessor)
    detail: str = ""


def _state(out: str, name: str, listed: dict[str, dict] | None) -> Finding:
    path = os.path.join(out, name)
    if not os.path.exists(path):
        return Finding(name, "missing" if listed and name in listed else "absent")
    if listed is None or name not in listed:
        return Finding(name, "unlisted")
    want = listed[name]
    if want.get("bytes") is not None and os.path.getsize(path) != want["bytes"]:
        return Finding(name, "damaged", f"{os.path.getsize(path)} bytes, the manifest says {want['bytes']}")
    if digest(path) != want["sha256"]:
        return Finding(name, "damaged", "its SHA-256 differs from the manifest's")
    return Finding(name, "verified")


class Verdict(NamedTuple):
    findings: list[Finding]
    checkpoint: str | None  # the checkpoint the run continues from (CHECKPOINT or PREVIOUS), if any
    iterations: int
    warning: str = ""


def inspect(out: str) -> Verdict:
    """Verify ``out`` without changing it (module docstring). Raises ConfigError (one line) when the
    run cannot continue; a fallback to the previous checkpoint is named in ``warning``."""
    listed = read_manifest(out)
    findings = {name: _state(out, name, listed) for name in KEPT}
    for name in ("config.toml", "scenarios.toml"):
        f = findings[name]
        if f.status in ("damaged", "missing"):
            raise ConfigError(
                f"{os.path.join(out, name)}: {f.detail or 'missing'} (the run directory was changed or "
                "damaged; nothing was run)"
            )
    new, old = findings[CHECKPOINT], findings[PREVIOUS]
    # the manifest lists the previous checkpoint's content as the newest: the run stopped after renaming
    # the checkpoint and before rewriting the manifest (so a newest checkpoint is newer than the manifest)
    vouched = bool(
        listed
        and CHECKPOINT in listed
        and os.path.exists(os.path.join(out, PREVIOUS))
        and digest(os.path.join(out, PREVIOUS)) == listed[CHECKPOINT]["sha256"]
    )
    if vouched:  # the previous checkpoint is the one the manifest lists as the newest
        findings[PREVIOUS] = Finding(PREVIOUS, "verified", f"the manifest's {CHECKPOINT}, renamed")

    def full_read(name):
        try:
            n = check_checkpoint(os.path.join(out, name))
        except ConfigError as exc:
            findings[name] = Finding(name, "damaged", str(exc).split(": ", 1)[-1])
            return None
        findings[name] = findings[name]._replace(detail=f"{n} iteration(s)")
        return n

    if new.status in ("verified", "unlisted") or (new.status == "damaged" and vouched):
        n = full_read(CHECKPOINT)
        if n is not None:
            if new.status == "damaged":  # vouched for: written after the manifest was last rewritten
                findings[CHECKPOINT] = Finding(
                    CHECKPOINT, "newer", f"{n} iteration(s), newer than the manifest"
                )
            return Verdict(list(findings.values()), CHECKPOINT, n)
    elif new.status == "absent" and not os.path.exists(os.path.join(out, PREVIOUS)):
        return Verdict(list(findings.values()), None, 0)  # no iteration finished yet
    why = findings[CHECKPOINT].detail or findings[CHECKPOINT].status
    if not os.path.exists(os.path.join(out, PREVIOUS)) or not (
        listed is None or old.status == "verified" or vouched
    ):
        raise ConfigError(
            f"{os.path.join(out, CHECKPOINT)}: {why}, and no verified previous checkpoint to continue "
            "from (nothing was run)"
        )
    n = full_read(PREVIOUS)
    if n is None:
        raise ConfigError(
            f"{os.path.join(out, CHECKPOINT)}: {why}; {PREVIOUS}: {findings[PREVIOUS].detail} "
            "(nothing was run)"
        )
    quiet = new.status == "missing" and vouched
    warning = (
        ""
        if quiet
        else (
            f"{os.path.join(out, CHECKPOINT)}: {why}; continuing from the previous "
            f"checkpoint ({n} iteration(s))"
        )
    )
    return Verdict(list(findings.values()), PREVIOUS, n, warning)


def verify_for_resume(out: str, log=None) -> Verdict:
    """:func:`inspect`, then delete derived files that fail (the run rewrites them from its checkpoint)
    and, where the previous checkpoint continues the run, set the failed newest one aside
    (``checkpoint.npz.damaged``), put the previous one in its place and rewrite the manifest; the
    warning goes to ``log``. Nothing is changed when verification fails."""
    verdict = inspect(out)
    for f in verdict.findings:  # derived files that fail are rewritten from the checkpoint
        if f.name in DERIVED and f.status == "damaged":
            os.unlink(os.path.join(out, f.name))
    if verdict.checkpoint == PREVIOUS:
        ck = os.path.join(out, CHECKPOINT)
        if os.path.exists(ck):
            os.replace(ck, ck + ".damaged")
        with open(os.path.join(out, PREVIOUS), "rb") as fh:
            atomic_write_bytes(ck, fh.read())
        write_manifest(out)
        verdict = verdict._replace(checkpoint=CHECKPOINT)
        if log is not None and verdict.warning:
            log(f"warning: {verdict.warning}")
    return verdict


def _method(ck: str) -> str:
    with np.load(ck) as z:
        return str(z["method"]) if "method" in z.files else "ga"


def describe(out: str, budget: int | None = None) -> list[str]:
    """``jaxuw check``'s lines: each kept file's state and what a resume would do (``budget``: the
    run's ``ga.generations``, so that a finished run says it is complete)."""
    try:
        verdict = inspect(out)
    except ConfigError as exc:
        return [f"not resumable: {exc}"]
    lines = [
        f"{f.name:22s} {f.status}{' (' + f.detail + ')' if f.detail else ''}"
        for f in verdict.findings
        if f.status != "absent"
    ]
    if verdict.checkpoint is None:
        lines.append("no checkpoint: a resume starts the run from its first iteration")
    elif verdict.warning:
        lines.append(f"resumable from the previous checkpoint: {verdict.warning}")
    elif budget is not None and verdict.iterations >= budget:
        unit = "generations" if _method(os.path.join(out, verdict.checkpoint)) == "ga" else "iterations"
        lines.append(
            f"complete: {verdict.iterations} of {budget} {unit} in {verdict.checkpoint}; a resume has "
            f"nothing to do (jaxuw tune --resume {out} --generations N, N > {budget}, continues it)"
        )
    else:
        of = "" if budget is None else f" of {budget}"
        lines.append(f"resumable: {verdict.iterations} iteration(s){of} in {verdict.checkpoint}")
    damaged = [f.name for f in verdict.findings if f.status == "damaged" and f.name in DERIVED]
    if damaged:
        lines.append(f"{', '.join(damaged)}: rewritten from the checkpoint when the run continues")
    return lines


__all__ = [
    "MANIFEST",
    "inspect",
    "verify_for_resume",
    "write_manifest",
    "rotate_checkpoint",
    "describe",
    "check_checkpoint",
]
