"""User mistakes as one readable line, and a diverged training run: the error types every command reports
the same way (the command lines' wrappers: :mod:`drpose.cli.user_errors`).

A mistake in what the user gave (a missing file, an unreadable video, a keypoint file without image size,
an unknown layout, a missing detector environment, a wrong checkpoint path) prints one line
``error: <what, which file, what to do>`` on stderr and exits with code 2, without a traceback. Anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations

from omegaconf.errors import MissingMandatoryValue

USER_ERROR_EXIT = 2
DIVERGED_EXIT = 3  # a training run stopped at its first NaN/inf (drpose.lit.divergence)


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


class TrainingDiverged(RuntimeError):
    """A NaN or infinite value appeared in training; the message says where (exit code :data:`DIVERGED_EXIT`)."""
