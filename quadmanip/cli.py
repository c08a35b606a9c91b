"""Command line: ``quadmanip <command>`` (also ``python -m quadmanip <command>``).

Each command is one ``_add_<name>`` function that registers its sub-parser and one
``_run_<name>`` function; :func:`main` only dispatches. Exit codes: 0 success, 1 the command
ran and found a failure (e.g. a gain condition, a diverged run), 2 bad arguments or input
files, 130 interrupted (Ctrl-C), 141 the reader of the output went away (``| head``).

Bad input is turned into a :class:`~quadmanip.errors.QuadmanipError` where it is read (the
scenario and gains parsers name the key and what is accepted); any other exception is a bug
and keeps its traceback.

Its length: the parsers and the small run functions of the commands that have no module of
their own (run, check-gains, scenarios, bench); each other command lives in its own module.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from . import _cli_base
from ._cli_base import _Parser, _RunState, _UsageError, output_folder
from ._lifeline import Terminated, clear_stop, request_stop, stop_aware_unraisablehook
from .compare import add_compare_command
from .errors import QuadmanipError
from .gains_file import (  # declared there, re-exported
    GainsFile,
    builtin_gains_path,
    config_from_gains_file,
    load_gains_toml,
    resolve_gains_path,
)
from .sweep_cli import add_parser as _add_sweep

__all__ = ["main", "load_gains_toml", "GainsFile", "builtin_gains_path", "resolve_gains_path"]

# ------------------------------------------------------------------------------ check-gains
def _add_check_gains(sub) -> None:
    p = sub.add_parser(
        "check-gains",
        help="check the gains against Theorem 3.2 and the position-chain conditions",
        description="Print the gain certificate; exit 1 when a required condition fails.",
    )
    p.add_argument(
        "--gains",
        metavar="FILE.toml",
        help="gains file ([attitude], [position], [certifier]; 'paper' for the shipped "
        "example, quadmanip/gains/paper.toml); default: the paper's gains",
    )
    p.add_argument("--params", dest="gains", help=argparse.SUPPRESS)  # older name of --gains
    p.add_argument(
        "--load-range",
        nargs=2,
        type=float,
        metavar=("MIN_KG", "MAX_KG"),
        help="allowed load mass range [kg] (default 0 0.11)",
    )
    p.add_argument("--thrust-max", type=float, help="largest commanded thrust u_max [N]")
    p.add_argument(
        "--gamma-arm-form", choices=("free_flight", "pivot"), help="Γarm form of the controller"
    )
    p.set_defaults(run=_run_check_gains)


def _run_check_gains(args: argparse.Namespace) -> int:
    from .control.certifier import certify_gains
    from .model import QuadManipModel

    settings: dict = {}
    attitude = position = None
    if args.gains is not None:
        gains = load_gains_toml(args.gains)
        attitude, position, settings = gains.attitude, gains.position, gains.certifier
    if args.load_range is not None:
        settings["load_mass_range_kg"] = tuple(args.load_range)
    if args.thrust_max is not None:
        settings["thrust_max_N"] = args.thrust_max
    if args.gamma_arm_form is not None:
        settings["gamma_arm_form"] = args.gamma_arm_form
    cert = certify_gains(QuadManipModel.from_params(), attitude, position, **settings)
    print(cert.table())
    for row in cert.failures:
        print(
            f"FAILED [{row.axis}] {row.condition}: value={row.value:.6g}, bound={row.bound:.6g}, "
            f"margin={row.margin:.6g}",
            file=sys.stderr,
        )
    return 0 if cert.passed else 1


# -------------------------------------------------------------------------------------- run
def _add_run(sub) -> None:
    p = sub.add_parser(
        "run",
        help="simulate a scenario and write metrics, trajectories, figures and an animation",
        description=(
            "Simulate SCENARIO ('paper', another built-in name, or a TOML file) and write "
            "metrics.json, trajectory.npz, fig3.png, fig4.png, animation.html (and "
            "trajectory.csv with --csv) into DIR. DIR holds one run: the files of a previous "
            "run there are replaced all or nothing, and those this run does not write are "
            "removed; files it did not write (yours) are never touched, and a run that would "
            "overwrite one is refused before it flies. Nothing is written unless the run "
            "completes (a run that diverges writes its diagnostic and files; Ctrl-C or "
            "SIGTERM writes nothing and exits 130 or 143)."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO", help="built-in name or TOML path")
    p.add_argument("--out", required=True, type=output_folder, metavar="DIR",
                   help="output folder")  # fmt: skip
    p.add_argument(
        "--meshcat",
        action="store_true",
        help="also show the run live in Meshcat (open the printed URL; the camera follows "
        "the vehicle)",
    )
    p.add_argument(
        "--speed",
        type=float,
        metavar="S",
        help="with --meshcat: playback speed, times real time (default 1)",
    )
    p.add_argument(
        "--meshcat-host",
        metavar="ADDRESS",
        help="with --meshcat: interface the page listens on (default 127.0.0.1, this machine "
        "only; 0.0.0.0 for every interface)",
    )
    p.add_argument(
        "--keep-open",
        action="store_true",
        help="with --meshcat: keep the Meshcat server answering after the run, until Ctrl-C",
    )
    p.add_argument(
        "--gains",
        type=Path,
        metavar="FILE.toml",
        help="controller gains file ([attitude], [position], [certifier]; 'paper' for the "
        "shipped example; the same file as check-gains --gains)",
    )
    rec = p.add_mutually_exclusive_group()
    rec.add_argument(
        "--record-every",
        type=int,
        metavar="N",
        help="record one step in N (default: the scenario's record_every; the paper: every "
        "step); metrics and figures use the recorded samples",
    )
    rec.add_argument(
        "--record-period",
        type=float,
        metavar="SECONDS",
        help="record every SECONDS of simulated time (a whole number of steps)",
    )
    p.add_argument(
        "--save-period",
        type=float,
        metavar="SECONDS",
        help="period of the samples written to trajectory.npz/.csv (default 0.01 s, or the "
        "recording period when longer; 0: every recorded sample)",
    )
    p.add_argument("--csv", action="store_true", help="also write trajectory.csv")
    p.add_argument("--no-figures", action="store_true", help="skip fig3.png and fig4.png")
    p.add_argument("--no-animation", action="store_true", help="skip animation.html")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--check-targets",
        action="store_true",
        help="exit 1 when a target of the paper scenario is missed (paper scenario only)",
    )
    p.set_defaults(run=_run_run)


def _run_run(args: argparse.Namespace) -> int:
    import json

    from .outputs import check_run_folder, run_names, write_run_outputs
    from .scenario import load_scenario
    from .simulation import ControllerConfig, simulate
    from .targets import check_targets, targets_table

    for option, given in (("--keep-open", args.keep_open), ("--speed", args.speed is not None),
                          ("--meshcat-host", args.meshcat_host is not None)):  # fmt: skip
        if given and not args.meshcat:
            raise _UsageError(f"{option} needs --meshcat")
    if args.speed is not None:
        from .visualization.live import check_speed

        check_speed(args.speed, "--speed")
    if args.meshcat_host is not None:
        from .visualization.live import check_host

        check_host(args.meshcat_host)
    scenario = load_scenario(args.scenario)  # fails before anything is written
    if args.check_targets and scenario.name != "paper":
        raise _UsageError(
            f"--check-targets checks the targets of the paper scenario; {args.scenario!r} is "
            f"scenario {scenario.name!r}, which has none: leave --check-targets out"
        )
    scenario = _with_recording(scenario, args.record_every, args.record_period)
    save_every = _save_every(scenario, args.save_period)
    _check_recording_fits(scenario)
    config = None
    if args.gains is not None:
        config = config_from_gains_file(args.gains, ControllerConfig)
    # every file the run will write is checked before it flies (a figure needs a sample)
    out = check_run_folder(args.out, run_names(not args.no_animation, not args.no_figures,
                                               args.csv))  # fmt: skip
    # The first step loads the per-step kernels (compiles them, the first time after
    # installing numba): said, and done before the progress bar and the live view start.
    _warm_up(scenario, config, quiet=args.no_progress)
    viewer = None
    if args.meshcat:
        from .model import QuadManipModel
        from .visualization import LiveViewer

        speed = 1.0 if args.speed is None else args.speed
        host = "127.0.0.1" if args.meshcat_host is None else args.meshcat_host
        from .simulation import initial_configuration

        model = QuadManipModel.from_params()
        viewer = LiveViewer(model, speed=speed, host=host,
                            ground_height_m=scenario.ground.height_m)  # fmt: skip
        # the first state, its clock and the grid are on the page before its URL is given
        viewer.start(initial_configuration(model, scenario)[0], t_s=0.0)
        print(f"Meshcat: {viewer.url} (playback at {speed:g}x real time)", flush=True)
    try:
        result = simulate(
            scenario,
            config=config,
            progress=not args.no_progress,
            on_sample=_cli_base._STATE.clocked(None if viewer is None else viewer.on_sample),
        )
        _cli_base._STATE.time_s = result.final_t_s
        if viewer is not None:
            viewer.on_sample(result.final_t_s, result.final_q)
            viewer.flush()  # the last frame on screen (bounded: a stalled viewer is dropped)
        written = write_run_outputs(
            result,
            out,
            animation=not args.no_animation,
            figures=not args.no_figures,
            csv=args.csv,
            save_every=save_every,
        )
        _cli_base._STATE.written = True
    except BaseException:
        if viewer is not None:
            _close_viewer_keeping(viewer)  # the stop or the error is what the user sees
        raise
    if viewer is not None:
        print(viewer.pace_report())
        if not args.keep_open:
            viewer.close()
    metrics = result.metrics()
    print(json.dumps(metrics, indent=2))
    if result.diagnostic is not None:
        print(
            f"diverged at t = {result.diagnostic.time_s:.6g} s: {result.diagnostic.cause}",
            file=sys.stderr,
        )
    missed = False
    if scenario.name == "paper":
        checks = check_targets(metrics)
        gains = "the paper's gains" if args.gains is None else f"gains from {args.gains}"
        print(f"\nTargets of the paper scenario ({gains}):")
        print(targets_table(checks))
        missed = not all(c.met for c in checks)
    print("\nwrote " + ", ".join(str(p) for p in written.values()))
    if viewer is not None and args.keep_open:
        viewer.serve_until_interrupted()  # until Ctrl-C, then stops the server
    if args.check_targets and missed:
        return 1
    return 0 if result.diagnostic is None else 1


def _warm_up(scenario, config, quiet: bool = False) -> None:
    """Take (and throw away) one step of ``scenario``'s closed loop, saying so on stderr
    unless ``quiet``: with compiled kernels (``quadmanip[fast]``) the first step of a process
    loads them from the cache, or compiles them (20–40 s) the first time after installing."""
    import time as _time

    from . import kernels
    from .simulation import warm_up

    if not quiet:
        what = (
            "loading the compiled kernels (the first run after installing numba compiles "
            "them: 20-40 s)"
            if kernels.ACTIVE == "fast"
            else "preparing the first step (plain-Python kernels)"
        )
        print(f"{scenario.name}: {what} ...", file=sys.stderr, flush=True)
    start = _time.perf_counter()
    warm_up(scenario, config=config)
    if not quiet:
        print(
            f"{scenario.name}: ready in {_time.perf_counter() - start:.1f} s; simulating",
            file=sys.stderr,
            flush=True,
        )


def _whole_steps(period_s: float, step_s: float, option: str) -> int:
    """``period_s`` as a whole number >= 1 of ``step_s``, or a usage error naming ``option``."""
    if not (math.isfinite(period_s) and period_s > 0):
        raise _UsageError(f"{option} {period_s:.6g}: expected a period > 0 s")
    n = round(period_s / step_s)
    if n < 1 or abs(n * step_s - period_s) > 1e-9 * max(1.0, period_s):
        raise _UsageError(
            f"{option} {period_s:.12g}: expected a whole multiple of {step_s:g} s "
            f"(e.g. {max(n, 1) * step_s:.12g} s)"
        )
    return int(n)


def _with_recording(scenario, record_every: int | None, record_period_s: float | None):
    """The scenario with the recording period of ``--record-every`` / ``--record-period``."""
    if record_period_s is not None:
        longest = scenario.n_steps * scenario.dt_s
        if math.isfinite(record_period_s) and record_period_s > longest * (1 + 1e-9):
            raise _UsageError(
                f"--record-period {record_period_s:.6g}: expected a period in "
                f"[{scenario.dt_s:g}, {longest:g}] s (at most the run's duration_s)"
            )
        record_every = _whole_steps(record_period_s, scenario.dt_s, "--record-period")
    if record_every is None:
        return scenario
    if not 1 <= record_every <= scenario.n_steps:
        raise _UsageError(
            f"--record-every {record_every}: expected a number of steps in 1..{scenario.n_steps}"
        )
    return scenario.replace(record_every=record_every)


def _save_every(scenario, save_period_s: float | None) -> int:
    """Recorded samples per saved sample for ``--save-period`` (default 0.01 s)."""
    from .outputs import DEFAULT_SAVE_PERIOD_S

    record_period_s = scenario.dt_s * scenario.record_every
    if save_period_s is None:
        return max(1, int(DEFAULT_SAVE_PERIOD_S / record_period_s + 1e-9))
    if save_period_s == 0:
        return 1
    if math.isfinite(save_period_s) and save_period_s > scenario.duration_s * (1 + 1e-9):
        raise _UsageError(
            f"--save-period {save_period_s:.6g}: expected 0 or a period in "
            f"[{record_period_s:g}, {scenario.duration_s:g}] s (at most the run's duration_s)"
        )
    return _whole_steps(save_period_s, record_period_s, "--save-period")


def _check_recording_fits(scenario) -> None:
    """Refuse, before simulating, a recording larger than ``RECORDING_LIMIT_BYTES``."""
    from .model import QuadManipModel
    from .results import RECORDING_LIMIT_BYTES, estimate_recording_bytes

    layout = QuadManipModel.from_params().layout
    need = estimate_recording_bytes(scenario, layout.nq, layout.nv)
    if need > RECORDING_LIMIT_BYTES:
        raise _UsageError(
            f"duration_s = {scenario.duration_s:g} s recorded every {scenario.record_every} "
            f"step(s) of {scenario.dt_s:g} s needs about {need / 1e9:.3g} GB of memory, above "
            f"the limit of {RECORDING_LIMIT_BYTES / 1e9:.3g} GB; record fewer samples "
            "(--record-every N, or record_every in the scenario) or shorten duration_s"
        )


# -------------------------------------------------------------------------------- scenarios
def _add_scenarios(sub) -> None:
    p = sub.add_parser(
        "scenarios",
        help="list the built-in scenarios",
        description="List the built-in scenarios (names usable as SCENARIO in 'quadmanip run').",
    )
    p.set_defaults(run=_run_scenarios)


def _run_scenarios(args: argparse.Namespace) -> int:
    from .scenario import builtin_scenarios, load_scenario

    names = builtin_scenarios()
    width = max(len(n) for n in names)
    for name in names:
        print(f"{name:<{width}}  {load_scenario(name).description}")
    return 0


# ------------------------------------------------------------------------------------ bench
def _add_bench(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="measure speed figures side by side (print a table, write JSON)",
        description="Measure import time, the paper scenario's real-time factor, the cost "
        "of one closed-loop step by part, and the MuJoCo closed loop (see quadmanip.bench).",
    )
    p.add_argument("--out", type=Path, metavar="FILE.json", help="also write the figures")
    p.add_argument("--quick", action="store_true", help="short measurements (smoke test)")
    p.add_argument("--markdown", action="store_true",
                   help="print the README's speed table (Markdown) instead of the text table")
    p.add_argument("--from", dest="from_json", type=Path, metavar="FILE.json",
                   help="measure nothing: print the table of figures saved by --out")
    p.set_defaults(run=_run_bench)


def _run_bench(args: argparse.Namespace) -> int:
    from .bench import (
        check_json_path,
        format_table,
        markdown_table,
        read_json,
        run_benchmark,
        write_json,
    )

    table = markdown_table if args.markdown else format_table
    if args.from_json is not None:
        for option, given in (("--out", args.out is not None), ("--quick", args.quick)):
            if given:
                raise _UsageError(f"{option} measures; --from only prints saved figures")
        print(table(read_json(args.from_json)))
        return 0
    if args.out is not None:
        check_json_path(args.out)  # before the benchmark, which takes minutes
    figures = run_benchmark(quick=args.quick, progress=sys.stderr)
    print(table(figures))
    if args.out is not None:
        print(f"wrote {write_json(figures, args.out)}")
    return 0


# ------------------------------------------------------------------------------------ main
_COMMANDS = (
    _add_run,
    _add_check_gains,
    _add_scenarios,
    add_compare_command,
    _add_sweep,
    _add_bench,
)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one sub-parser per command."""
    from ._version import __version__

    parser = _Parser(prog="quadmanip", description="Quadrotor with a 3-joint arm.")
    parser.add_argument("--version", action="version", version=f"quadmanip {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in _COMMANDS:
        add(sub)
    return parser


def _close_viewer_keeping(viewer) -> None:
    """Stop the live viewer while another exception (Ctrl-C, SIGTERM, a failed run) is on
    its way: a failure to stop it is said in one line and does not replace that exception."""
    try:
        viewer.close()
    except Exception as exc:  # noqa: BLE001 - the exception in flight is the one to report
        print(f"quadmanip: the Meshcat server did not stop cleanly: {exc}", file=sys.stderr)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's last flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no file descriptor (e.g. captured by a test)
        pass


def _stop_signals_raise() -> dict:
    """SIGTERM and SIGHUP raise :class:`Terminated` (main thread only); previous handlers."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None:
            previous[sig] = signal.signal(sig, request_stop)
    return previous


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    import signal

    _cli_base._STATE = _RunState()
    state = _cli_base._STATE
    clear_stop()
    parser = build_parser()
    previous = _stop_signals_raise()
    previous_hook = sys.unraisablehook
    sys.unraisablehook = stop_aware_unraisablehook(previous_hook)
    try:
        args = parser.parse_args(argv)
        code = int(args.run(args))
        sys.stdout.flush()
        return code
    except QuadmanipError as exc:
        print(f"quadmanip {args.command}: error: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        where = "" if state.time_s is None else f" at t = {state.time_s:.6g} s"
        done = state.kept or (
            "the run's files were written" if state.written else "nothing written"
        )
        what = "interrupted"
        if isinstance(exc, Terminated):
            what = f"stopped by {signal.Signals(exc.signum).name}"
        print(f"{what}{where}; {done}", file=sys.stderr)
        return 128 + exc.signum if isinstance(exc, Terminated) else 130
    except BrokenPipeError:  # the reader went away (e.g. `quadmanip scenarios | head -2`)
        _silence_stdout()
        return 141
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        sys.unraisablehook = previous_hook
        clear_stop()
