"""Reading a scenario file for a CLI command: every problem printed at its field path, exit 2
(shared by ``drawbar`` and its study subcommands)."""
from __future__ import annotations

import sys


def _print_problems(path: str, problems) -> None:
    print(f"drawbar: invalid scenario {path}:", file=sys.stderr)
    for p, m in problems:
        print(f"  {p}: {m}" if p else f"  {m}", file=sys.stderr)


def load_or_exit(path: str):
    """The validated scenario and its text, or exit 2 with every problem."""
    from drawbar.consists.scenario import ScenarioError, load_file

    try:
        return load_file(path)
    except ScenarioError as exc:
        _print_problems(path, exc.problems)
        raise SystemExit(2)


def build_check_or_exit(sc, path: str):
    """The builder's check of a validated scenario (the train and its build info), or exit 2."""
    from drawbar.consists.builder import check
    from drawbar.consists.scenario import ScenarioError

    try:
        return check(sc)
    except ScenarioError as exc:
        _print_problems(path, exc.problems)
        raise SystemExit(2)
