"""Command-line interface: ``ehservo <command>``; one module per command in this package.

A command module defines ``register(subparsers) -> None`` (adds its parser and sets
``func=run`` on it) and ``run(args) -> int`` (an exit code from :mod:`ehservo.cli.codes`).
:func:`main` discovers every module of the package, so adding a command is one file.

Errors caused by input (bad TOML, unknown keys, out-of-range values, missing files,
unusable output paths) print one line ``ehservo: error: <key>: <what is wrong and what is
allowed>`` and exit with status 2; nothing is written. Ctrl-C exits 130 and writes
nothing.

Plugins (user modules that register laws, estimators, plants, references, disturbances,
integrators, metrics or commands by name) are imported before anything is resolved: the
global option ``--plugin MODULE`` (repeatable, before the command; a module name or a
``.py`` path), the environment variable ``EHSERVO_PLUGINS`` and the ``ehservo.plugins``
entry points (:mod:`ehservo.config.registry`). Study workers import the same plugins.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import pkgutil
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import TextIO

from ehservo import __version__
from ehservo.cli import codes
from ehservo.errors import ConfigError, ConfigWarning, EhservoError, SimulationError

Handler = Callable[[argparse.Namespace], int]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and the usage exit status of :mod:`codes`."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"ehservo: error: {message}", file=sys.stderr)
        raise SystemExit(codes.USAGE)


def command_modules() -> list[str]:
    """The command modules of this package (every module not starting with '_' except codes)."""
    import ehservo.cli as pkg

    return sorted(
        m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_") and m.name != "codes"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="ehservo",
        description="Electro-hydraulic servo simulation and control (Mihajlov et al. 2002 and beyond).",
    )
    parser.add_argument("--version", action="version", version=f"ehservo {__version__}")
    parser.add_argument(
        "--plugin", metavar="MODULE", action="append", default=[],
        help="import MODULE (a module name or a .py file) first, so the names it registers work in every "
             "command and worker (repeatable; also EHSERVO_PLUGINS, os.pathsep-separated, and the "
             "'ehservo.plugins' entry points)",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    for name in command_modules():
        importlib.import_module(f"ehservo.cli.{name}").register(sub)
    from ehservo.config.registry import COMMANDS

    for name, command in COMMANDS.items():  # commands that plugins registered (after the built-in ones)
        if name in sub.choices:
            raise ConfigError("--plugin", f"a plugin registers the command {name!r}, which is built in")
        command.register(sub)
    return parser


def plugin_arguments(argv: Sequence[str]) -> list[str]:
    """The ``--plugin`` values among the global options, i.e. before the command name.

    They are needed before the parser is built (a plugin may add a command), so they are
    read here by hand, exactly where argparse will accept them.
    """
    out: list[str] = []
    it = iter(argv)
    for token in it:
        if token == "--plugin":
            value = next(it, None)
            if value is None:
                break  # argparse reports the missing value
            out.append(value)
        elif token.startswith("--plugin="):
            out.append(token[len("--plugin="):])
        elif token == "--" or not token.startswith("-"):
            break  # the command: what follows is its own
    return out


def _one_line(exc: BaseException) -> str:
    """The message on one line, whatever a value in it contained."""
    return str(exc).replace("\r", "\\r").replace("\n", "\\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    Called without ``argv`` (the ``ehservo`` command itself), the process ignores Ctrl-C
    and SIGTERM from the moment the command has finished: the interpreter's shutdown
    (joining threads, unloading numba) takes a while, and a signal then used to end a
    finished command by SIGTERM's default action (exit -15) instead of its own status.
    """
    try:
        return _main(argv)
    finally:
        if argv is None:
            import signal

            for s in (signal.SIGINT, signal.SIGTERM):
                signal.signal(s, signal.SIG_IGN)


@contextlib.contextmanager
def _config_warnings_one_line() -> Iterator[None]:
    """Print each :class:`~ehservo.errors.ConfigWarning` as ``ehservo: warning: <key>: <what>`` (one line)."""
    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                 file: TextIO | None = None, line: str | None = None) -> None:
            if isinstance(message, ConfigWarning):
                print(f"ehservo: warning: {_one_line(message)}", file=sys.stderr)
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.simplefilter("default", ConfigWarning)  # once per message, whatever the caller's filters
        warnings.showwarning = show
        yield


def _main(argv: Sequence[str] | None) -> int:
    with _config_warnings_one_line():
        return _main_checked(argv)


def _main_checked(argv: Sequence[str] | None) -> int:
    from ehservo._signals import interrupts_deferred, sigterm_as_interrupt

    try:
        # from the first moment: building the parser imports every command (~1.5 s), and a
        # `kill` then must end like one later on (exit 130, one line), not by SIGTERM's default
        with sigterm_as_interrupt():  # `kill` stops every command like Ctrl-C: exit 130, nothing half-written
            with interrupts_deferred():  # every command module is imported here: none is left half-imported
                from ehservo.config.registry import load_plugins

                # before the parser (a plugin may add a command) and before any name is resolved
                load_plugins(plugin_arguments(sys.argv[1:] if argv is None else argv), "--plugin")
                parser = build_parser()
            args = parser.parse_args(argv)
            func: Handler = args.func
            return func(args)
    except SimulationError as exc:  # the work failed (a worker died, the scheduler was lost): not bad input
        print(f"ehservo: error: {_one_line(exc)}", file=sys.stderr)
        return codes.FAILED
    except EhservoError as exc:
        print(f"ehservo: error: {_one_line(exc)}", file=sys.stderr)
        return codes.USAGE
    except KeyboardInterrupt:
        print("ehservo: interrupted; nothing was written for the unfinished part", file=sys.stderr)
        return codes.INTERRUPTED
    except BrokenPipeError:  # e.g. `ehservo params | head`: the reader left, nothing is wrong
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return codes.OK
    except Exception as exc:
        from ehservo.study.execution import compile_error

        error = compile_error(exc)  # a user law numba cannot compile is bad input, named in one line
        if error is None:
            raise
        print(f"ehservo: error: {_one_line(error)}", file=sys.stderr)
        return codes.USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
