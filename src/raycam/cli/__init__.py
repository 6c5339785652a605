"""The ``raycam`` command.

One subcommand per module ``raycam/cli/cmd_<name>.py``; each module defines ``NAME``,
``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``. Subcommands are found by name,
so adding a command is adding a file.

Status: 0 success, 1 the work ran but produced no usable result (e.g. every calibration
failed), 130 interrupted (Ctrl-C: one line, no traceback), 2 a user error (bad option, unreadable input, unusable --out), printed as one line
``raycam <command>: error: <problem>``. Output folders are written whole or not at all
(:func:`raycam._atomic.atomic_directory`), checked before any work
(:func:`raycam._atomic.check_output_folder`).
"""

from __future__ import annotations

import argparse
import importlib
import io
import pkgutil
import sys
from typing import Sequence

from .. import __version__


def _commands():
    pkg = importlib.import_module(__name__)
    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
        if info.name.startswith("cmd_"):
            yield importlib.import_module(f"{__name__}.{info.name}")


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (the usage is in ``--help``), and an option's
    value that starts with ``-`` taken as its value (``--size -5x10``, ``--fov -inf``: argparse
    took them for unknown options and said only "expected one argument"), so that the option's
    own check names it and the accepted form."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_known_args(self, args=None, namespace=None):  # type: ignore[override]
        args = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(self._dash_values(args), namespace)

    def _dash_values(self, args: list[str]) -> list[str]:
        """``--opt -x`` as ``--opt=-x`` where ``--opt`` takes a value and ``-x`` is neither an
        option (nor an abbreviation of one) nor a number argparse reads as a value already."""
        out, i = [], 0
        while i < len(args):
            a = args[i]
            if a == "--":
                return out + args[i:]
            act = self._option_string_actions.get(a)
            nxt = args[i + 1] if i + 1 < len(args) else None
            if (act is not None and act.nargs != 0 and nxt is not None and nxt.startswith("-") and nxt != "-"
                    and not self._negative_number_matcher.match(nxt) and not self._names_option(nxt)):
                out.append(f"{a}={nxt}")
                i += 2
                continue
            out.append(a)
            i += 1
        return out

    def _names_option(self, text: str) -> bool:
        head = text.split("=", 1)[0]
        return head in self._option_string_actions or (
            head.startswith("--") and any(o.startswith(head) for o in self._option_string_actions))


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The description as written; option help wrapped at spaces only (not inside
    ``hyperbolic-mirror`` or ``--out-dir``)."""

    def _split_lines(self, text, width):
        import textwrap

        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="raycam",
        description="Cameras as sets of projection rays: calibrate, classify, pose and reconstruct.",
    )
    parser.add_argument("--version", action="version", version=f"raycam {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for mod in _commands():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=(mod.__doc__ or mod.HELP),
                           formatter_class=_HelpFormatter)
        mod.add_arguments(p)
        names = {a.dest: (a.option_strings[-1] if a.option_strings else a.metavar or a.dest.upper())
                 for a in p._actions if a.dest != "help"}
        p.set_defaults(_run=mod.run, _names=names)
    return parser


def _option_of(args: argparse.Namespace, filename) -> str | None:
    """The option (``--corners``) or argument (``CAMERA``) whose value is ``filename``, if any."""
    for dest, name in getattr(args, "_names", {}).items():
        value = getattr(args, dest, None)
        if any(isinstance(v, str) and v == str(filename) for v in (value if isinstance(value, list) else [value])):
            return name
    return None


def _printable_output() -> None:
    """Print what cannot be encoded (a file name that is not UTF-8 holds surrogates) as escapes:
    with a strict encoding such as ``PYTHONIOENCODING=utf-8`` printing it was an error after the
    work had run."""
    for stream in (sys.stdout, sys.stderr):
        if isinstance(stream, io.TextIOWrapper):
            stream.reconfigure(errors="backslashreplace")


def main(argv: Sequence[str] | None = None) -> int:
    _printable_output()
    parser = build_parser()
    args = parser.parse_args(argv)  # --help, --version and usage errors raise SystemExit (0, 0, 2)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        # Ctrl-C: one line, not a traceback from wherever the work was; every output is written
        # whole or not at all, so what an interrupted run leaves is its earlier state
        print(f"raycam {args.command}: interrupted; every output is as it was before this run "
              "(a fleet keeps the cameras it finished)", file=sys.stderr)
        return 130
    except (ValueError, TypeError, OSError) as exc:
        # every user error (bad values, unreadable or corrupted files, an --out that cannot be
        # a folder): one line naming the problem, exit status 2
        msg = " ".join(str(exc).split()) or type(exc).__name__
        if isinstance(exc, OSError) and exc.filename is not None:
            if exc.strerror:  # "[Errno 2] No such file or directory: 'x'" -> "No such file or directory: x"
                msg = f"{exc.strerror}: {exc.filename}"
            elif str(exc.filename) not in msg:
                msg = f"{msg}: {exc.filename}"
            option = _option_of(args, exc.filename)
            if option:
                msg = f"{option}: {msg}"
        print(f"raycam {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
