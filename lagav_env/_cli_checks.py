"""What every command-line entry shares: errors in one line, checked before the work starts.

``lagav``, ``lagav train`` (its own parser) and ``python -m lagav_env.baselines.evaluate`` parse
with :class:`Parser` and run through :func:`run`, which turns the errors a user can cause into one
line on stderr: a mistake (``ValueError``, :class:`UsageError`, a missing optional extra, an
``OSError`` on a user's path) exits 2, Ctrl-C exits 130 and says what was kept. :func:`require`
imports an optional extra's modules, :func:`out_folder` and :func:`out_file` check an output path,
before any work; :func:`override` parses ``--set KEY=VALUE``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from lagav_env import checks

#: Exit codes: a usage error, an interrupt (128 + SIGINT).
USAGE, INTERRUPTED = 2, 130


class UsageError(ValueError):
    """A mistake on the command line, found before the work starts; the message is the whole line."""


class MissingExtra(UsageError, ImportError):
    """An optional extra that a command needs is not installed; the message says how to install it."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, caught by a command that says what it kept (the message, e.g. "wrote nothing")."""


_TOML = () if sys.version_info >= (3, 11) else ("tomli",)  # the stdlib's tomllib before 3.11
#: The optional extras of pyproject.toml -> the modules a command imports from them.
EXTRAS = {
    "render": ("matplotlib", "imageio"),
    "baselines": ("pyrvo",),
    "ray": ("ray",),
    "train": ("stable_baselines3", "torch", "tensorboard", *_TOML),
    "rllib": ("ray.rllib", "torch"),
}


def install(extra: str) -> str:
    """The install line of an optional extra, for a wheel and for a source checkout."""
    return f'pip install "lagav_env[{extra}]" (source checkout: pip install -e ".[{extra}]")'


def require(extra: str, *modules: str, needs: str, hint: str = "") -> None:
    """Import ``modules`` (default: all of :data:`EXTRAS` ``[extra]``), or raise :class:`MissingExtra`
    naming the missing module and the install line; ``needs`` says who needs it ("the figures
    need"), ``hint`` is appended (another way out)."""
    for module in modules or EXTRAS[extra]:
        try:
            importlib.import_module(module)
        except ImportError as err:
            missing = err.name or module
            raise MissingExtra(f"{needs} {missing}, which is not installed: {install(extra)}{hint}") from None


def _writable_base(path: Path, option: str, target: Path) -> None:
    """``target``'s nearest existing folder must be a writable folder."""
    base = next((p for p in (target, *target.parents) if p.exists()), Path("."))
    if not base.is_dir():
        raise UsageError(f"{option} {path}: {base} is a file, not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {path}: cannot write in {base} (permission denied)")


def out_folder(path: str | os.PathLike, option: str = "--out") -> Path:
    """``path`` as an output folder that can be created or written, or :class:`UsageError`."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path} is a file; an output folder is needed")
    _writable_base(path, option, path)
    return path


def out_file(path: str | os.PathLike, suffixes: tuple[str, ...], option: str = "--out") -> Path:
    """``path`` as an output file with one of ``suffixes`` that can be written, or :class:`UsageError`."""
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise UsageError(f"{option} {path}: the suffix must be {' or '.join(suffixes)}")
    if path.is_dir():
        raise UsageError(f"{option} {path} is a folder; an output file is needed")
    _writable_base(path, option, path.parent)
    return path


def _argument(check: Callable[..., Any], text: str, value: Any, *args: Any) -> Any:
    """``check("", value, *args)`` of :mod:`lagav_env.checks` as an argparse type: its error is an
    ``ArgumentTypeError`` quoting ``text`` (argparse names the option)."""
    try:
        return check("", value, *args)
    except checks.CheckError as err:
        raise argparse.ArgumentTypeError(f"must {err.requirement}, got {text!r}") from None


def _parsed(kind: type, text: str) -> Any:
    """``kind(text)``, or ``text`` itself (which every check refuses) when it does not parse."""
    try:
        return kind(text)
    except ValueError:
        return text


def integer(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``."""
    return lambda text: _argument(checks.integer, text, _parsed(int, text), minimum)


def seconds(text: str) -> float:
    """An argparse type: a finite number > 0."""
    return _argument(checks.positive, text, _parsed(float, text))


def plain(text: str) -> str:
    """reST markup out of a docstring for ``-h``: ``:func:`x``` and double backticks become plain x."""
    return re.sub(r":\w+:`~?([^`]+)`", r"\1", text).replace("``", "")


def add_video_options(parser: argparse.ArgumentParser, default_out: str) -> None:
    """The options every video command shares: ``--out``, ``--seed``, ``--steps``, ``--every``,
    ``--fps`` (defaults from :mod:`lagav_env.render`)."""
    from lagav_env.render import DEFAULT_EVERY

    parser.add_argument(
        "--out", default=default_out, help="output file, .gif or .mp4 (.mp4 needs imageio-ffmpeg)"
    )
    parser.add_argument("--seed", type=integer(0), default=0, help="reset and policy seed (default 0)")
    parser.add_argument(
        "--steps", type=integer(1), default=None, help="stop after this many steps (default: episode end)"
    )
    parser.add_argument(
        "--every",
        type=integer(1),
        default=DEFAULT_EVERY,
        help=f"keep every k-th frame (default {DEFAULT_EVERY})",
    )
    parser.add_argument("--fps", type=integer(1), default=20, help="frames per second (default 20)")


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (no usage block) and exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(USAGE, f"{self.prog}: error: {message} (see {self.prog} -h)\n")


def fail(prog: str, message: object) -> int:
    """Print ``prog: error: message`` as one line on stderr; returns the exit code 2."""
    print(f"{prog}: error: {' '.join(str(message).split())}", file=sys.stderr)
    return USAGE


def run(prog: str, command: Callable[[], int]) -> int:
    """``command()``, with the errors a user causes as one line on stderr (exit 2) and Ctrl-C as
    ``prog: interrupted; <what was kept>`` (exit 130). Anything else is a bug and propagates."""
    try:
        return command()
    except KeyboardInterrupt as err:
        kept = " ".join(str(err).split()) or "nothing was written"
        start = "\r" if sys.stderr.isatty() else ""  # over the terminal's ^C
        print(f"{start}{prog}: interrupted; {kept}", file=sys.stderr)
        return INTERRUPTED
    except (ValueError, MissingExtra) as err:  # UsageError, ConfigError, the API's own checks
        return fail(prog, err)
    except OSError as err:  # a user's path that could not be read or written
        return fail(prog, f"{err.strerror or err}: {err.filename}" if err.filename else err)


def entry_point(
    prog: str, doc: str, add_arguments: Callable, command: Callable, argv: list[str] | None
) -> int:
    """A module's ``main``: parse ``argv`` with the options ``add_arguments(parser)`` adds (the
    description is ``doc``'s first line), then ``command(args)`` through :func:`run`."""
    parser = Parser(prog=prog, description=plain(doc.split("\n")[0]))
    add_arguments(parser)
    args = parser.parse_args(argv)
    return run(prog, lambda: command(args))


def override(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` (``--set``): VALUE as JSON where it parses (``N=6``, ``mu=[1, 2]``), else the
    plain string (``packing=valid``)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"overrides are KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value
