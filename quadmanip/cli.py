"""Command line: ``quadmanip <command>`` (also ``python -m quadmanip <command>``).

Each command is one ``_add_<name>`` function that registers its sub-parser and one
``_run_<name>`` function; :func:`main` only dispatches. Exit codes: 0 success, 1 the command
ran and found a failure (e.g. a gain condition), 2 bad arguments or input files.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import QuadmanipError
from .sweep_cli import add_parser as _add_sweep

__all__ = ["main", "load_gains_toml", "GainsFile"]

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line on stderr and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


class _UsageError(QuadmanipError):
    """A bad argument or input file (exit code 2)."""


_ATTITUDE_KEYS = {
    "lambda": "lambda_",
    "rho": "rho",
    "inner_limit_Nm": "inner_limit_Nm",
    "outer_limit_Nm": "outer_limit_Nm",
}
_AXIS_KEYS = ("a1", "a2", "a3", "accel_limit_m_s2")
_CERTIFIER_KEYS = ("load_mass_range_kg", "thrust_max_N", "gamma_arm_form")


def _check_keys(table: dict, accepted: Sequence[str], where: str) -> None:
    for key in table:
        if key not in accepted:
            raise _UsageError(
                f"unknown key {key!r} in [{where}]; accepted keys: {', '.join(accepted)}"
            )


class GainsFile:
    """Gains and certifier settings read from a TOML file (see :func:`load_gains_toml`)."""

    def __init__(self, attitude, position, certifier: dict) -> None:
        self.attitude = attitude
        self.position = position
        self.certifier = certifier


def load_gains_toml(path: str | Path) -> GainsFile:
    """Read ``[attitude]``, ``[position]`` (``form``, ``[position.x|y|z]`` with ``a1``, ``a2``,
    ``a3``, ``accel_limit_m_s2``) and ``[certifier]`` tables; missing keys keep the defaults,
    unknown keys are an error naming the key and the accepted ones."""
    from dataclasses import replace

    from .control.attitude import AttitudeGains
    from .control.position import PositionGains

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise _UsageError(f"cannot read gains file {str(path)!r}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise _UsageError(f"gains file {str(path)!r} is not valid TOML: {exc}") from None
    _check_keys(data, ("attitude", "position", "certifier"), "top level")
    for name, table in data.items():
        if not isinstance(table, dict):
            raise _UsageError(f"{name!r} must be a table ([{name}]); got {table!r}")
    att_table = data.get("attitude", {})
    _check_keys(att_table, tuple(_ATTITUDE_KEYS), "attitude")
    attitude = AttitudeGains(**{_ATTITUDE_KEYS[k]: v for k, v in att_table.items()})
    pos_table = dict(data.get("position", {}))
    _check_keys(pos_table, ("form", "x", "y", "z"), "position")
    position = PositionGains()
    axes = {}
    for ax in ("x", "y", "z"):
        sub = pos_table.pop(ax, {})
        if not isinstance(sub, dict):
            raise _UsageError(f"position.{ax} must be a table ([position.{ax}]); got {sub!r}")
        _check_keys(sub, _AXIS_KEYS, f"position.{ax}")
        axes[ax] = replace(getattr(position, ax), **sub)
    position = PositionGains(**axes, form=pos_table.get("form", position.form))
    cert = data.get("certifier", {})
    _check_keys(cert, _CERTIFIER_KEYS, "certifier")
    return GainsFile(attitude, position, dict(cert))


# ------------------------------------------------------------------------------ check-gains
def _add_check_gains(sub) -> None:
    p = sub.add_parser(
        "check-gains",
        help="check the gains against Theorem 3.2 and the position-chain conditions",
        description="Print the gain certificate; exit 1 when a required condition fails.",
    )
    p.add_argument("--params", type=Path, help="TOML file with [attitude], [position] gains")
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
    if args.params is not None:
        gains = load_gains_toml(args.params)
        attitude, position, settings = gains.attitude, gains.position, gains.certifier
    if args.load_range is not None:
        settings["load_mass_range_kg"] = tuple(args.load_range)
    if args.thrust_max is not None:
        settings["thrust_max_N"] = args.thrust_max
    if args.gamma_arm_form is not None:
        settings["gamma_arm_form"] = args.gamma_arm_form
    if "load_mass_range_kg" in settings:
        settings["load_mass_range_kg"] = tuple(settings["load_mass_range_kg"])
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
            "metrics.json, trajectory.npz, trajectory.csv, fig3.png, fig4.png and "
            "animation.html into DIR. Nothing is written unless the run completes."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO", help="built-in name or TOML path")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    p.add_argument("--meshcat", action="store_true", help="also stream the run to Meshcat")
    p.add_argument(
        "--keep-open",
        action="store_true",
        help="with --meshcat: leave the Meshcat server running after the command ends",
    )
    p.add_argument(
        "--gains",
        type=Path,
        metavar="FILE.toml",
        help="controller gains ([attitude], [position], [certifier]: same file as check-gains)",
    )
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

    from .outputs import check_output_dir, write_run_outputs
    from .scenario import load_scenario
    from .simulation import ControllerConfig, simulate
    from .targets import check_targets, targets_table

    if args.keep_open and not args.meshcat:
        raise _UsageError("--keep-open needs --meshcat")
    scenario = load_scenario(args.scenario)  # fails before anything is written
    config = None
    if args.gains is not None:
        config = _config_from_gains_file(args.gains, ControllerConfig)
    out = check_output_dir(args.out)
    viewer = None
    on_sample = None
    if args.meshcat:
        from .model import QuadManipModel
        from .visualization import LiveViewer

        viewer = LiveViewer(QuadManipModel.from_params(), keep_open=args.keep_open).start()
        print(f"Meshcat: {viewer.url}", flush=True)

        def on_sample(t_s, q):
            viewer.display(q)

    try:
        result = simulate(
            scenario, config=config, progress=not args.no_progress, on_sample=on_sample
        )
        if viewer is not None:
            viewer.display(result.final_q)
        written = write_run_outputs(result, out, animation=not args.no_animation)
    finally:
        if viewer is not None and not args.keep_open:
            viewer.close()
    metrics = result.metrics()
    print(json.dumps(metrics, indent=2))
    if result.diagnostic is not None:
        print(
            f"diverged at t = {result.diagnostic.time_s:.4g} s: {result.diagnostic.cause}",
            file=sys.stderr,
        )
    missed = False
    if scenario.name == "paper":
        checks = check_targets(metrics)
        print("\nTargets of the paper scenario (default parameters):")
        print(targets_table(checks))
        missed = not all(c.met for c in checks)
    print("\nwrote " + ", ".join(str(p) for p in written.values()))
    if viewer is not None and args.keep_open:
        print(f"Meshcat server left running at {viewer.url} (pid {viewer.pid})")
    if args.check_targets and missed:
        return 1
    return 0 if result.diagnostic is None else 1


def _config_from_gains_file(path: Path, config_type):
    """A controller configuration from a gains file; prints whether Theorem 3.2 certifies it
    (an uncertified set still runs: it is the user's experiment)."""
    from .control.certifier import DEFAULT_LOAD_RANGE_KG, certify_gains
    from .model import QuadManipModel

    gains = load_gains_toml(path)
    load_range = tuple(gains.certifier.get("load_mass_range_kg", DEFAULT_LOAD_RANGE_KG))
    settings = {k: v for k, v in gains.certifier.items() if k != "load_mass_range_kg"}
    cert = certify_gains(
        QuadManipModel.from_params(),
        gains.attitude,
        gains.position,
        load_mass_range_kg=load_range,
        **settings,
    )
    verdict = "certified" if cert.passed else "NOT certified (see quadmanip check-gains)"
    print(f"gains from {path}: {verdict} for loads {load_range[0]:g}-{load_range[1]:g} kg")
    return config_type(
        attitude=gains.attitude, position=gains.position, certified_load_range_kg=load_range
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


# ------------------------------------------------------------------------------------ main
_COMMANDS = (_add_run, _add_check_gains, _add_scenarios, _add_sweep)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one sub-parser per command."""
    parser = _Parser(prog="quadmanip", description="Quadrotor with a 3-joint arm.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except QuadmanipError as exc:
        print(f"quadmanip {args.command}: error: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    except TypeError as exc:  # a wrong value type in a TOML file reaching a dataclass
        print(f"quadmanip {args.command}: error: {exc}".splitlines()[0], file=sys.stderr)
        return 2
