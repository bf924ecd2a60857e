"""What every ``icelattice`` subcommand shares: its config arguments and its one-line error.

:func:`config_args` adds ``--debug``, ``--config FILE`` and ``--set KEY=VALUE`` (and, for
the trade-off commands, ``--tradeoff FILE``) to a subcommand's parser; :func:`fail`
prints ``icelattice CMD: error: MESSAGE`` on one line (see
:func:`icelattice.config.one_line_error`) and returns the exit status 2 of bad input.
"""
from __future__ import annotations

import argparse
import sys

from icelattice.config import one_line_error

#: Exit status of a command refused for bad input (a config key, a file, an argument).
EXIT_BAD_INPUT = 2


def debug_arg(p: argparse.ArgumentParser) -> None:
    """``--debug``, also accepted after the subcommand (SUPPRESS keeps the top-level value)."""
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show tracebacks (also: run-batch lets a failing realisation stop the batch)")


def config_args(p: argparse.ArgumentParser, *, example: str = "solver.alpha=0",
                tradeoff_file: bool = False) -> None:
    """``--debug``, ``--config FILE``, ``--set KEY=VALUE`` (repeatable) and, with
    ``tradeoff_file``, ``--tradeoff FILE``; ``example`` is the ``--set`` shown in the help."""
    debug_arg(p)
    p.add_argument("--config", metavar="FILE", default=None,
                   help="YAML configuration (default: the paper study's defaults)")
    if tradeoff_file:
        p.add_argument("--tradeoff", metavar="FILE", default=None,
                       help="trade-off config file holding a 'tradeoff' section "
                            "(e.g. config/tradeoff.yaml), laid under the config's own")
    p.add_argument("--set", dest="overrides", metavar="KEY=VALUE", action="append", default=[],
                   help=f"override one config key, e.g. --set {example} (repeatable)")


def fail(cmd: str, error: BaseException | str) -> int:
    """Print ``icelattice CMD: error: ...`` (one line) to stderr; return :data:`EXIT_BAD_INPUT`."""
    print(f"icelattice {cmd}: error: {one_line_error(error) if isinstance(error, BaseException) else error}",
          file=sys.stderr)
    return EXIT_BAD_INPUT
