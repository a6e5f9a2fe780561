"""User mistakes as one readable line: the error type for them and the wrapper every command line uses.

A mistake in what the user gave (a missing file, an unreadable video, a keypoint file without image size,
an unknown layout, a missing detector environment, a wrong checkpoint path) prints one line
``error: <what, which file, what to do>`` on stderr and exits with code 2, without a traceback. Anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any, TypeVar

from omegaconf import DictConfig
from omegaconf.errors import MissingMandatoryValue

USER_ERROR_EXIT = 2
F = TypeVar("F", bound=Callable[..., Any])


class UserError(ValueError):
    """Something the user gave is wrong; the message names it and says what to do."""


# What a user mistake raises: UserError (and its subclasses: drpose.data.validation.PoseDataError, the BVH and
# ASF/AMC parse errors); FileNotFoundError / FileExistsError, which drpose raises for paths the user gave,
# naming them; a mandatory option missing from the command line.
USER_ERRORS: tuple[type[BaseException], ...] = (UserError, FileNotFoundError, FileExistsError, MissingMandatoryValue)


def one_line(err: BaseException) -> str:
    """The message of ``err`` on one line (an OmegaConf error: just the missing key and how to give it)."""
    if isinstance(err, MissingMandatoryValue):
        key = getattr(err, "full_key", None) or str(err).split(":")[-1].strip()
        return f"{key} is required: add {key}=<value> to the command line"
    text = str(err) if not (isinstance(err, FileNotFoundError) and err.filename) else f"{err.strerror}: {err.filename}"
    return " ".join(text.split()) or type(err).__name__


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
                from drpose.config_checks import check_run_config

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
                from drpose.config_checks import check_overrides

                try:
                    check_overrides(config_name, sys.argv[1:])
                except UserError as err:
                    print(f"error: {one_line(err)}", file=sys.stderr, flush=True)
                    raise SystemExit(USER_ERROR_EXIT) from None
            return main(*args, **kwargs)

        return wrapper  # type: ignore[return-value]

    return decorate
