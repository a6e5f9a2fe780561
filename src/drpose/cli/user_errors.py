"""The one error path of every command: a user mistake (:data:`drpose.errors.USER_ERRORS`) becomes one
``error:`` line on stderr and exit code 2, a diverged training run one line and exit code 3; a bug in drpose
keeps its traceback. In a sweep (``-m``) the error line is printed and the job is marked failed, so the other
jobs run and keep their rows (:mod:`drpose.reporting.sweep_summary`). The Hydra commands (train, eval, predict, export) wear two decorators:

    @reports_override_errors("eval")   # above @hydra.main
    @hydra.main(...)
    @reports_user_errors               # below it: the task function
    def main(cfg): ...

Hydra composes the config once. Until the task function starts, what Hydra writes to stderr is held back: if
Hydra then fails (an override it cannot apply: ``data.roots=...``, ``data=cmuu``), the override is checked
(:func:`drpose.cli.config_checks.check_overrides`) and one line replaces Hydra's several; any other failure
gets Hydra's own text. Runs with Hydra flags (``--multirun``, ``--cfg``, ``--help``, ...) are left to Hydra.
The task function first sets torch's threads (``threads``, :mod:`drpose.threads`) and checks the run's config
(:func:`drpose.cli.config_checks.check_run_config`), so a wrong data folder is one line before Lightning
prints anything. The argparse commands (``drpose-prepare``, ``drpose-bench``) use
:class:`OneLineArgumentParser` and ``@reports_user_errors`` on ``main(argv)``.
"""

from __future__ import annotations

import argparse
import functools
import io
import sys
from collections.abc import Callable
from typing import Any, TypeVar

from omegaconf import DictConfig

from drpose.errors import DIVERGED_EXIT, USER_ERROR_EXIT, USER_ERRORS, TrainingDiverged, UserError, one_line

# torch, Lightning and the config checks are imported where they are used, not here: every command imports
# this module, and the commands that need no torch (the table modules) answer at once.

F = TypeVar("F", bound=Callable[..., Any])


class _HeldStderr:
    """stderr held back while Hydra composes; given back when the task function starts."""

    real: Any = None

    @classmethod
    def hold(cls) -> None:
        cls.real, sys.stderr = sys.stderr, io.StringIO()

    @classmethod
    def release(cls) -> str:
        """Give stderr back; returns what was held (empty when nothing is held)."""
        if cls.real is None:
            return ""
        held, sys.stderr, cls.real = sys.stderr.getvalue(), cls.real, None
        return held


def _error(message: str, code: int) -> None:
    print(f"error: {message}", file=sys.stderr, flush=True)
    raise SystemExit(code)


def reports_user_errors(func: F) -> F:
    """Run ``func``; a user mistake becomes one ``error:`` line and exit 2, a diverged run one line and exit 3.
    Given a Hydra config (the task function), it first gives stderr back, sets the threads and checks the
    run's config."""
    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            if args and isinstance(args[0], DictConfig):
                from drpose.cli.config_checks import check_run_config
                from drpose.threads import configure_threads

                _HeldStderr.release()
                configure_threads(args[0].get("threads", "auto"))  # before any torch work
                check_run_config(args[0])
            return func(*args, **kwargs)
        except (*USER_ERRORS, TrainingDiverged) as err:
            from drpose.lit.trainer import is_multirun

            if is_multirun():  # a sweep job: Hydra marks it failed and runs the others (summary.csv)
                print(f"error: {one_line(err)}", file=sys.stderr, flush=True)
                raise
            _error(one_line(err), DIVERGED_EXIT if isinstance(err, TrainingDiverged) else USER_ERROR_EXIT)

    return wrapper  # type: ignore[return-value]


def reports_override_errors(config_name: str) -> Callable[[F], F]:
    """Put it above ``@hydra.main``: an override Hydra cannot apply becomes one ``error:`` line, exit 2,
    with the config composed once (the module docstring)."""
    def decorate(main: F) -> F:
        @functools.wraps(main)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            if args or kwargs or any(a.startswith("-") for a in sys.argv[1:]):
                return main(*args, **kwargs)
            _HeldStderr.hold()
            try:
                return main()
            except SystemExit as exit_:
                held = _HeldStderr.release()
                if held and exit_.code not in (0, None):  # Hydra failed before the task function started
                    from drpose.cli.config_checks import check_overrides

                    try:
                        check_overrides(config_name, sys.argv[1:])
                    except UserError as err:
                        _error(one_line(err), USER_ERROR_EXIT)
                sys.stderr.write(held)
                raise
            finally:
                sys.stderr.write(_HeldStderr.release())

        return wrapper  # type: ignore[return-value]

    return decorate


class OneLineArgumentParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage mistakes (unknown or missing sub-command, bad option) print one
    ``error:`` line that points to ``--help`` and exit 2, like every other user mistake (argparse prints the
    usage and the error on two lines). Its sub-command parsers are of the same class."""

    def error(self, message: str):  # type: ignore[override]
        _error(f"{self.prog}: {message} (see {self.prog} --help)", USER_ERROR_EXIT)
