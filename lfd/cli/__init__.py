"""The ``lfd`` command line: ``lfd COMMAND [options]``; ``lfd COMMAND --help`` for each.

Commands are thin wrappers around library functions:

=============  ==================================================================================
``bench``      benchmarks at the paper's sizes (``lfd.cli.bench``)
``evaluate``   seeded success-rate trials of skills x methods, CSV out (``lfd.eval.trials``)
``demos``      generate demonstrations with the simulated teacher (``lfd.sim.datasets``)
``learn``      learn a skill from ``data/demos`` and report timings/stiffness (``lfd.cli.skill``)
``run``        execute a skill once with a method, optional disturbance and video
``figures``    regenerate the book's figure and table files (``lfd.cli.figures``)
=============  ==================================================================================
"""

from __future__ import annotations

import importlib
import sys

#: command -> (module, function, one-line help); each function takes ``argv`` and returns a code.
COMMANDS: dict[str, tuple[str, str, str]] = {
    "bench": ("lfd.cli.bench", "bench_main", "benchmarks at the paper's sizes (--json: JSON last)"),
    "evaluate": ("lfd.eval.trials", "evaluate_main", "seeded trials of skills x methods -> CSV"),
    "demos": ("lfd.sim.datasets", "demos_main", "generate demonstrations with the simulated teacher"),
    "learn": ("lfd.cli.skill", "learn_main", "learn a skill from data/demos; timings, stiffness"),
    "run": ("lfd.cli.skill", "run_main", "execute a skill once (method, disturbance, video)"),
    "figures": ("lfd.cli.figures", "figures_main", "regenerate the book's figure and table files"),
}


def _usage() -> str:
    from lfd import __version__

    lines = [
        f"usage: lfd COMMAND [options]    (lfd {__version__})",
        "",
        "Learning forceful manipulation skills from multi-modal demonstrations",
        "(replication of Le et al., IROS 2021).",
        "",
        "commands:",
    ]
    for name, (_, _, text) in COMMANDS.items():
        lines.append(f"  {name:<10} {text}")
    lines += ["", "Run 'lfd COMMAND --help' for the options of a command."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    if argv[0] == "--version":
        from lfd import __version__

        print(f"lfd {__version__}")
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd not in COMMANDS:
        print(f"lfd: unknown command {cmd!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module, func, _ = COMMANDS[cmd]
    fn = getattr(importlib.import_module(module), func)
    try:
        return int(fn(rest) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"lfd {cmd}: error: {exc}", file=sys.stderr)
        return 2

