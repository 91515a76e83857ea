"""The ``ytgen`` group and what its commands share: the error-to-one-line group, option helpers.

Exit codes are listed once, in :mod:`yterm_gen.errors`: 0 ok, 1 bad input or failure, 2 usage,
3 refused for safety (a limit would be exceeded).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from yterm_gen import __version__
from yterm_gen.errors import YtgenError
from yterm_gen.resources import default_platform_path

if TYPE_CHECKING:
    from yterm_gen.platform import Platform

# Commands import what they use when they run (numpy, the kinematics, the compiler...), so that
# ``ytgen --help`` and a usage error answer at once.

#: Cueing algorithms (yterm_gen.cueing_run.ALGORITHM_NAMES describes them; a test keeps the two equal).
CUEING_ALGORITHMS = ("cwa", "ssc", "ssc-cascade", "mpc", "mpc-causal")


class _ErrorToLine(click.ClickException):
    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class YtgenGroup(click.Group):
    """Click group that turns the application's known errors into one line and an exit code."""

    def invoke(self, ctx: click.Context) -> Any:
        import warnings

        said: set[str] = set()

        def note(message: Any, category: type, *args: Any, **kwargs: Any) -> None:
            from yterm_gen.tables import TableNote

            if issubclass(category, TableNote):
                if str(message) not in said:  # a file read twice is said once
                    said.add(str(message))
                    click.echo(f"note: {message}", err=True)
            else:
                show(message, category, *args, **kwargs)

        show = warnings.showwarning
        warnings.showwarning = note
        try:
            return super().invoke(ctx)
        except YtgenError as exc:
            raise _ErrorToLine(str(exc), exc.exit_code) from None
        except OSError as exc:
            import errno

            # A disk that fills or a folder that cannot be written, wherever it happens: one line.
            if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM):
                where = f"{exc.filename}: " if exc.filename else ""
                raise _ErrorToLine(f"{where}cannot write ({exc.strerror})", 1) from None
            raise
        except Exception as exc:
            import sys

            kinematics = sys.modules.get("kinematics.geometry")
            # A kinematics error can only come from a command that imported the kinematics.
            if kinematics is not None and isinstance(exc, kinematics.KinematicsError):
                raise _ErrorToLine(str(exc), 1) from None
            raise
        finally:
            warnings.showwarning = show


def _platform_option(func: Any) -> Any:
    return click.option(
        "--platform", "platform_path", type=click.Path(exists=True, dir_okay=False, path_type=Path),
        default=None, help="Platform file (default: the bundled data/platforms/colivri.toml).",
    )(func)


def _servo_option(func: Any) -> Any:
    return click.option(
        "--servo", "servo_path", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
        help="Servo file written by ytgen identify: its amplifier gain, delay, friction and the card's gain "
             "scale replace the platform file's and card profile's estimates (ytgen docs tune).",
    )(func)


def _parallel_options(func: Any) -> Any:
    func = click.option(
        "--scheduler", default=None, metavar="ADDRESS",
        help="Run the independent evaluations on this Dask distributed scheduler (host:port) instead of "
             "local processes; needs pip install 'ytgen[dask]' and workers that see the same input files.")(func)
    return click.option(
        "-j", "--jobs", type=click.IntRange(1, 512), default=None,
        help="Local processes for the independent evaluations  [default: every core]; 1 runs them in this "
             "process. The results are the same for any number.")(func)


def _load(platform_path: Path | None, servo_path: Path | None = None) -> Platform:
    from yterm_gen.platform import load_platform

    return load_platform(platform_path or default_platform_path(), servo=servo_path)


class MotionPath(click.ParamType):
    """A motion file, or the name of a bundled one (``tm1``, ``combined``, ...: ``ytgen motion list``)."""

    name = "motion"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Path:
        from yterm_gen.api import motion_path
        from yterm_gen.errors import InputError

        try:
            return motion_path(value)
        except InputError as exc:
            self.fail(str(exc), param, ctx)


MOTION = MotionPath()


def _deprecated(old: str, new: str, dest: str, **kwargs: Any) -> Any:
    """A renamed option's old spelling: still accepted for a release, hidden from --help, with a
    deprecation message on standard error when used."""

    def note(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        if value not in (None, (), False):
            click.echo(f"ytgen: {old} is deprecated and goes in the next release; use {new}", err=True)
        return value

    return click.option(old, dest, hidden=True, callback=note, **kwargs)


def _renamed(new_value: Any, old_value: Any, new: str, old: str) -> Any:
    """The value of a renamed option given under either spelling (not both)."""
    if old_value in (None, ()):
        return new_value
    if new_value not in (None, ()):
        raise click.UsageError(f"{old} is the old spelling of {new}: give one of them")
    return old_value


def _output_option(help_text: str) -> Any:
    return click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
                        help=help_text)


@click.group(cls=YtgenGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ytgen")
def main() -> None:
    """Compile, check and analyse Stewart-platform motion for the Yaskawa SMC-2000 card.

    Conventions (frames, units, CSV columns): ytgen docs conventions. Exit codes: 0 success,
    1 bad input or failure, 2 usage error, 3 refused because a platform limit would be
    exceeded, 4 the program does not fit the card.
    """


def _vector3(ctx: click.Context, param: click.Parameter, value: str) -> tuple[float, float, float]:
    import math

    try:
        parts = tuple(float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected three numbers x,y,z in metres, got {value!r}") from None
    if len(parts) != 3 or not all(math.isfinite(v) and abs(v) <= 5.0 for v in parts):
        raise click.BadParameter(f"expected three finite numbers x,y,z in metres, within 5 m, got {value!r}")
    return parts  # type: ignore[return-value]


def _log_option(ctx: click.Context, param: click.Parameter, value: str) -> tuple[tuple[str, ...], float]:
    from yterm_gen.compiler.plan import FIELDS

    if value in ("none", ""):
        return (), 0.0
    fields, _, period = value.partition("@")
    names = tuple(f.strip() for f in fields.split(",") if f.strip())
    bad = [f for f in names if f not in FIELDS]
    if bad or not period.endswith("ms"):
        raise click.BadParameter(f"expected FIELDS@PERIODms with fields from {', '.join(FIELDS)}, e.g. "
                                 f"pos,err@50ms, or none; got {value!r}")
    try:
        ms = float(period[:-2])
    except ValueError:
        raise click.BadParameter(f"period {period!r} is not a number of ms") from None
    if ms < 2:
        raise click.BadParameter("the logging period must be at least 2 ms")
    return names, ms / 1000.0


def _params_files(files: tuple[Path, ...], old: dict[str, Path | None]) -> dict[str, Path | None]:
    """Parameter files by the algorithm each names (its 'algorithm' key), merged with the
    deprecated per-algorithm options."""
    import tomllib

    out = dict(old)
    for path in files:
        try:
            algorithm = tomllib.loads(path.read_text(encoding="utf-8")).get("algorithm")
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise YtgenError(f"{path}: not a readable TOML file ({exc})") from None
        if algorithm not in ("cwa", "ssc", "mpc"):
            raise YtgenError(f"{path}: key 'algorithm' is {algorithm!r}; expected \"cwa\", \"ssc\" or \"mpc\"")
        if out.get(algorithm) is not None:
            raise click.UsageError(f"two parameter files for {algorithm}: {out[algorithm]} and {path}")
        out[algorithm] = path
    return out


def _port_option(func: Any) -> Any:
    func = click.option("--baud", type=click.IntRange(300, 1_000_000), default=None,
                        help="Baud rate (default: the card profile's).")(func)
    return click.option("--port", required=True,
                        help="Serial device (/dev/ttyS0, COM3) or pyserial URL (socket://HOST:PORT, ytsim://).")(func)


def _client(port: str, baud: int | None, timeout: float = 2.0) -> Any:
    from yterm_gen.card import default_card_path, load_card_profile
    from yterm_gen.link.client import CardClient

    profile = load_card_profile(default_card_path())
    return CardClient(port, baudrate=baud or profile["serial.baud"], rtscts=profile["serial.rtscts"],
                      timeout=timeout), profile


def _timeout_option(func: Any) -> Any:
    return click.option("--timeout", "reply_timeout", type=click.FloatRange(0.05, 60.0), default=2.0,
                        show_default=True, help="Deadline of each reply from the card [s]; output that keeps "
                        "coming does not extend it. After a timeout the link resynchronises before the next "
                        "command.")(func)
