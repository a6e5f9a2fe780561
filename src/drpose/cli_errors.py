"""The wrappers every command line uses: a user mistake (:data:`drpose.errors.USER_ERRORS`) becomes one
``error:`` line on stderr and exit code 2, checked as early as possible (:mod:`drpose.config_checks`)."""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Callable
from typing import Any, TypeVar

from omegaconf import DictConfig

from drpose.config_checks import check_overrides, check_run_config
from drpose.errors import USER_ERROR_EXIT, USER_ERRORS, UserError, one_line

F = TypeVar("F", bound=Callable[..., Any])


def reports_user_errors(func: F) -> F:
    """Run ``func``; a user mistake becomes one ``error:`` line on stderr and exit code 2.

    Put it under ``@hydra.main`` (Hydra prints a shortened traceback for any exception that leaves the task
    function and exits 1; a ``SystemExit`` passes through it unchanged). Given a Hydra config, it first runs
    :func:`drpose.config_checks.check_run_config` (the data files exist), so that such a mistake is reported
    before Lightning prints anything.
    """
    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            if args and isinstance(args[0], DictConfig):
                check_run_config(args[0])
            return func(*args, **kwargs)
        except USER_ERRORS as err:
            print(f"error: {one_line(err)}", file=sys.stderr, flush=True)
            raise SystemExit(USER_ERROR_EXIT) from None

    return wrapper  # type: ignore[return-value]


def reports_override_errors(config_name: str) -> Callable[[F], F]:
    """Put it above ``@hydra.main``: a command-line override Hydra cannot apply becomes one ``error:`` line, exit 2.

    Hydra reports such a mistake (``data.roots=...``, a key that is not in the config; ``data=cmuu``, an
    unknown option; a malformed override) in several lines and exits 1 before the task function runs.
    This composes the config with the same overrides first (:func:`drpose.config_checks.check_overrides`).
    Runs with Hydra flags (``--multirun``, ``--cfg``, ``--help``, ...) are left to Hydra.
    """
    def decorate(main: F) -> F:
        @functools.wraps(main)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            if not args and not kwargs:  # called as the command line's entry point
                try:
                    check_overrides(config_name, sys.argv[1:])
                except UserError as err:
                    print(f"error: {one_line(err)}", file=sys.stderr, flush=True)
                    raise SystemExit(USER_ERROR_EXIT) from None
            return main(*args, **kwargs)

        return wrapper  # type: ignore[return-value]

    return decorate


class OneLineArgumentParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage mistakes (unknown or missing sub-command, bad option) print one
    ``error:`` line that points to ``--help`` and exit 2, like every other user mistake (argparse prints the
    usage and the error on two lines). Its sub-command parsers are of the same class."""

    def error(self, message: str):  # type: ignore[override]
        print(f"error: {self.prog}: {message} (see {self.prog} --help)", file=sys.stderr, flush=True)
        raise SystemExit(USER_ERROR_EXIT)
