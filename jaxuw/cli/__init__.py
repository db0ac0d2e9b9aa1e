"""Command line: ``jaxuw simulate | tune | compare | plot | check | cache``.

Every user error (bad flag, bad value, malformed config, unwritable output) ends with one line on
stderr, ``jaxuw <command>: error: <field>: <what is allowed> (got …)``, and exit code 2, before
anything is computed or written. A write that fails while a command runs (a full disk, a quota, a
read-only or forbidden folder: :data:`jaxuw.run.io.WRITE_ERRNOS`) is one line naming the path, exit
code 2, and the files and folders the command created are removed again, except a run directory that
holds a checkpoint (``jaxuw tune --resume`` continues it; the line says how).
"""

from __future__ import annotations

import os
import sys

from jaxuw.cli.compare_cmd import cmd_compare, cmd_plot
from jaxuw.cli.files_cmd import cmd_cache, cmd_check
from jaxuw.cli.parser import EXIT_USAGE, UsageError, build_parser, flagged
from jaxuw.cli.simulate_cmd import cmd_simulate
from jaxuw.cli.tune_cmd import cmd_tune
from jaxuw.config import ConfigError
from jaxuw.run import xla_setup
from jaxuw.run.io import is_write_error, journal, undo
from jaxuw.run.rundir import RunWriteError

COMMANDS = {
    "simulate": cmd_simulate,
    "tune": cmd_tune,
    "compare": cmd_compare,
    "plot": cmd_plot,
    "check": cmd_check,
    "cache": cmd_cache,
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    xla_setup.configure()  # one device per core, one kernel per loop (before JAX starts)
    parser = build_parser()
    cmd = next((a for a in argv if not a.startswith("-")), None)
    try:
        if not argv:
            parser.print_usage(sys.stderr)
            print(
                "jaxuw: error: name a command (simulate, tune, compare, plot, check, cache); jaxuw --help explains each",
                file=sys.stderr,
            )
            return EXIT_USAGE
        args = parser.parse_args(argv)
        from jaxuw.run import compile_cache

        compile_cache.enable()  # JAXUW_COMPILE_CACHE=0 turns it off
        with journal() as written:
            try:
                return COMMANDS[args.command](args)
            except (ConfigError, OSError) as exc:
                if isinstance(exc, OSError) and not is_write_error(exc):
                    raise
                kept = undo(written, keep=holds_checkpoint)
                if isinstance(exc, OSError):
                    raise ConfigError(write_failure(exc, kept)) from None
                if isinstance(exc, RunWriteError) and not kept and exc.path:  # no checkpoint to resume
                    raise ConfigError(
                        f"cannot write {exc.path} ({exc.strerror}); nothing was written"
                    ) from None
                raise
    except UsageError as exc:
        print(f"{'jaxuw ' + cmd if cmd in COMMANDS else 'jaxuw'}: error: {exc}", file=sys.stderr)
    except ConfigError as exc:
        print(
            f"{'jaxuw ' + cmd if cmd in COMMANDS else 'jaxuw'}: error: {flagged(str(exc), argv)}",
            file=sys.stderr,
        )
    return EXIT_USAGE


def holds_checkpoint(folder: str) -> bool:
    """Whether ``folder`` is a run directory with a checkpoint (kept after a failed write: resumable)."""
    from jaxuw.run.manifest import PREVIOUS
    from jaxuw.run.rundir import CHECKPOINT

    return any(os.path.exists(os.path.join(folder, n)) for n in (CHECKPOINT, PREVIOUS))


def write_failure(exc: OSError, kept: list[str]) -> str:
    """The one line for a failed write: the path, why, and what is left."""
    where = exc.filename or "a file"
    if kept:
        return (
            f"cannot write {where} ({exc.strerror}); the run in {kept[0]} keeps its last checkpoint: free "
            f"space, then continue with: jaxuw tune --resume {kept[0]}"
        )
    return f"cannot write {where} ({exc.strerror}); nothing was written"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
