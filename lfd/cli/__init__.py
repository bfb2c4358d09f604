"""The ``lfd`` command line: ``lfd [--debug] COMMAND [options]``; ``lfd COMMAND --help`` for each.

Commands are thin wrappers around library functions (:data:`COMMANDS`). Every error reaches the
user as one line, ``lfd COMMAND: error: ...``, naming the problem and, where there is one, the
option; ``--debug`` shows the traceback instead. Exit codes (:data:`EXIT_CODES`): 0 done, 1 the
command ran but something failed (a trial raised, a dataset has problems, a benchmark failed),
2 bad input (arguments, files, data), 3 an internal error (a bug: please report it with the
traceback of ``--debug``), 130 interrupted (Ctrl-C).

``python -m lfd`` is the same command.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback

from lfd import __version__

__all__ = ["main", "COMMANDS", "EXIT_CODES", "ArgumentParser", "CliError"]

#: command -> (module, function, one-line help); each function takes ``argv`` and returns a code.
#: Modules are imported when their command runs, so that ``lfd --help`` stays instant.
COMMANDS: dict[str, tuple[str, str, str]] = {
    "bench": ("lfd.cli.bench", "bench_main", "benchmarks at the paper's sizes (--json: JSON last)"),
    "evaluate": ("lfd.cli.evaluate", "evaluate_main", "seeded trials of skills x methods -> CSV"),
    "demos": ("lfd.cli.data", "demos_main", "record demonstrations with the simulated teacher"),
    "verify": ("lfd.cli.data", "verify_main", "check a dataset (files, skill, units, manifest)"),
    "learn": ("lfd.cli.skill", "learn_main", "learn a skill from data/demos; timings, stiffness"),
    "run": ("lfd.cli.skill", "run_main", "execute a skill once (method, disturbance, video)"),
    "sweep": ("lfd.cli.sweep", "sweep_main", "sweeps kept under data/results (trials, "
              "new-poses, ablations)"),
    "assembly": ("lfd.cli.sweep", "assembly_main", "the seven skills chained in one scene"),
    "figures": ("lfd.cli.figures", "figures_main", "regenerate the book's figure and table files"),
}

#: Exit status -> meaning (shown by ``lfd --help``).
EXIT_CODES: dict[int, str] = {
    0: "done",
    1: "ran, but something failed (a trial raised, a dataset has problems, a benchmark failed)",
    2: "bad input: arguments, files or data (the message names the problem)",
    3: "internal error (a bug: rerun with --debug and report the traceback)",
    130: "interrupted (Ctrl-C); finished results were kept",
}


class CliError(ValueError):
    """An error of the user's input that a command reports as one line (exit status 2)."""


class ArgumentParser(argparse.ArgumentParser):
    """``argparse`` with one-line errors: ``prog: error: argument --seed: ...`` (exit 2), no
    usage block (``--help`` shows it)."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


#: Exceptions that mean bad input (exit 2): raised for a wrong argument, a missing or existing
#: file, a malformed archive or dataset (lfd.io.FormatError is a ValueError).
INPUT_ERRORS = (CliError, ValueError, OSError, KeyError)


def _usage() -> str:
    lines = [
        f"usage: lfd [--debug] COMMAND [options]    (lfd {__version__})",
        "",
        "Learning forceful manipulation skills from multi-modal demonstrations",
        "(replication of Le et al., IROS 2021).",
        "",
        "commands:",
    ]
    for name, (_, _, text) in COMMANDS.items():
        lines.append(f"  {name:<10} {text}")
    lines += ["", "options:", "  --debug    show the traceback of an error instead of one line",
              "  --version  print the version", "", "exit status:"]
    lines += [f"  {code:<4} {text}" for code, text in EXIT_CODES.items()]
    lines += ["", "Run 'lfd COMMAND --help' for the options of a command."]
    return "\n".join(lines)


def _message(exc: BaseException) -> str:
    """The first line of an exception's text (with its type where the text alone is unclear)."""
    text = str(exc).strip()
    if isinstance(exc, KeyError) and exc.args:
        text = f"missing key {exc.args[0]!r}"
    if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in text:
        text = f"{exc.filename}: {exc.strerror or text}"
    first = text.splitlines()[0] if text else type(exc).__name__
    more = len(text.splitlines()) - 1
    return first + (f" (+{more} more lines; --debug shows them)" if more > 0 else "")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv[:1]
    if debug:
        argv = argv[1:]
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    if argv[0] == "--version":
        print(f"lfd {__version__}")
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd not in COMMANDS:
        print(f"lfd: error: unknown command {cmd!r} (commands: {', '.join(COMMANDS)})",
              file=sys.stderr)
        return 2
    module, func, _ = COMMANDS[cmd]
    try:
        fn = getattr(importlib.import_module(module), func)
        return int(fn(rest) or 0)
    except KeyboardInterrupt:
        print(f"lfd {cmd}: interrupted", file=sys.stderr)
        return 130
    except SystemExit as e:  # argparse (--help, bad arguments) and commands that exit
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    except Exception as e:  # noqa: BLE001 - every error reaches the user as one line
        if debug:
            traceback.print_exc()
        if type(e).__name__ == "TrialsFailed":  # lfd.eval.parallel.TrialsFailed
            print(f"lfd {cmd}: {len(e.failures)} of {len(e.results)} trials raised, first "
                  f"{e.failures[0]}; the finished ones are kept, and rows with reason 'error' "
                  "are written; --resume retries the failed ones", file=sys.stderr)
            return 1
        if isinstance(e, INPUT_ERRORS):
            print(f"lfd {cmd}: error: {_message(e)}", file=sys.stderr)
            return 2
        print(f"lfd {cmd}: internal error: {type(e).__name__}: {_message(e)} "
              "(rerun with --debug for the traceback)", file=sys.stderr)
        return 3
