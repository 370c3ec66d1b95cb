"""The error types of confbench.

Every *expected* failure (a bad file, a wrong layout, an unknown name, a
mismatched input) raises a subclass of :class:`ConfbenchError`.  The CLI turns
these into one-line messages with exit code 1; anything else is a bug.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Optional


class ConfbenchError(Exception):
    """Base class of every error confbench raises on purpose."""


class FormatError(ConfbenchError):
    """A file could not be read as the expected format.

    ``path`` names the file, ``problem`` says what is wrong (and ideally what
    was expected).
    """

    def __init__(self, path, problem: str):
        self.path = Path(path) if path is not None else None
        self.problem = problem
        super().__init__(f"{path}: {problem}")


class DatasetError(ConfbenchError):
    """A dataset layout is missing, incomplete or inconsistent."""


class InputError(ConfbenchError):
    """An input (prediction, relative depth, confidence map) does not fit its frame."""


class AmbiguousInputError(InputError):
    """Several files match one frame of an input folder (e.g. ``<id>.npy`` beside a colour-mapped
    ``<id>.png``); confbench never picks one. ``candidates`` lists the matching paths.

    A refusal, never a missing file: ``--skip-missing`` does not turn it into a skip.
    """

    def __init__(self, message: str, candidates: Iterable = ()):
        self.candidates = [Path(p) for p in candidates]
        super().__init__(message)


class ConfigError(ConfbenchError):
    """A configuration file or command-line combination is invalid."""


class UnknownNameError(ConfbenchError, KeyError):
    """A name was looked up in a registry that does not hold it."""

    def __init__(self, kind: str, name: str, known: Iterable[str]):
        import difflib

        known = sorted(known)
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
        msg = f"unknown {kind} '{name}'"
        if close:
            msg += f"; did you mean {', '.join(repr(c) for c in close)}?"
        msg += f" (known: {', '.join(known) if known else 'none'})"
        self.kind, self.name, self.known = kind, name, known
        super().__init__(msg)

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


class MissingInputError(ConfbenchError):
    """A method needs an input the runner cannot provide for this frame.

    The runner records these as a counted skip with the message, not a crash.
    """

    def __init__(self, method: str, need: str, why: Optional[str] = None):
        self.method, self.need = method, need
        msg = f"method '{method}' needs '{need}'"
        if why:
            msg += f": {why}"
        super().__init__(msg)


#: the command-line flag with which a user says a file may run code when read (``UnsafeFileError``)
TRUST_FLAG = "--trust-checkpoint"


class RunFailedError(ConfbenchError):
    """A run that finished but did not succeed (a method failed, a task was lost, ...): the
    message is the one line ``confbench run`` prints; ``out`` is the results folder, which keeps
    every finished result."""

    def __init__(self, message: str, out):
        self.out = out
        super().__init__(message)


class UnsafeFileError(FormatError):
    """A file would run code when read (a pickle asking for a callable outside the allow-list):
    refused before anything in it is executed. ``wanted`` is the ``module.qualname`` it asked for.
    """

    def __init__(self, path, wanted: str, flag: str = TRUST_FLAG):
        self.wanted = wanted
        super().__init__(path, f"refused: its pickle asks for {wanted}, outside the allow-list of data "
                               f"types (a pickle's globals can run code when loaded); if you trust this "
                               f"file, rerun with {flag}")
