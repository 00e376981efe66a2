"""The `viapoint` command line: a thin layer over env, optimizers, experiments and service."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["UsageError", "main"]


class UsageError(Exception):
    """Bad input from the command line: printed as one line, exit status 2."""


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from env import Problem, list_scenarios, load_scenario

    for name in list_scenarios():
        scenario = load_scenario(name)
        line = f"{name:18s} robot={scenario.robot if isinstance(scenario.robot, str) else 'inline'}"
        line += f"  obstacles={len(scenario.obstacles)}  variants={','.join(scenario.variants) or '-'}"
        if args.initial:
            with Problem(scenario) as problem:
                m = problem.report(problem.initial_x).metrics
            line += (
                f"\n  initial: T={m['duration_s']:.2f} s  energy={m['energy_J']:.2f} J"
                f"  f3={m['power_sq_integral']:.2f} W²s  clearance={m['clearance_m']:.4f} m"
                f"  ee_error={m['ee_error_m']:.2e} m"
            )
        print(line)
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:
    from env import CATALOGUE

    for name, robot in CATALOGUE.items():
        print(f"{name:16s} {robot.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="viapoint", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    scenarios = commands.add_parser("scenarios", help="list the shipped scenarios")
    scenarios.add_argument("--initial", action="store_true", help="also print initial-trajectory metrics")
    scenarios.set_defaults(handler=_cmd_scenarios)
    commands.add_parser("robots", help="list the robot catalogue").set_defaults(handler=_cmd_robots)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except (UsageError, ValueError, KeyError, FileNotFoundError) as error:
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        print(f"viapoint {args.command}: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
