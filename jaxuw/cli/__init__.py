"""Command line: ``jaxuw simulate | tune | compare | plot | check | cache``.

Every user error (bad flag, bad value, malformed config, unwritable output) ends with one line on
stderr, ``jaxuw <command>: error: <field>: <what is allowed> (got …)``, and exit code 2, before
anything is computed or written.
"""

from __future__ import annotations

import sys

from jaxuw.cli.compare_cmd import cmd_compare, cmd_plot
from jaxuw.cli.files_cmd import cmd_cache, cmd_check
from jaxuw.cli.parser import EXIT_USAGE, UsageError, build_parser, flagged
from jaxuw.cli.simulate_cmd import cmd_simulate
from jaxuw.cli.tune_cmd import cmd_tune
from jaxuw.config import ConfigError
from jaxuw.run import xla_setup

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
        return COMMANDS[args.command](args)
    except UsageError as exc:
        print(f"{'jaxuw ' + cmd if cmd in COMMANDS else 'jaxuw'}: error: {exc}", file=sys.stderr)
    except ConfigError as exc:
        print(
            f"{'jaxuw ' + cmd if cmd in COMMANDS else 'jaxuw'}: error: {flagged(str(exc), argv)}",
            file=sys.stderr,
        )
    return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
