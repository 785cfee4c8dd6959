"""Errors that cross the public API.  Every message names the file (when there is one) and the problem,
so the CLI and the Blender add-on can show it to a person as it is."""

from __future__ import annotations


class LapError(Exception):
    """Base of every error LAP Face raises on purpose."""


class ConfigError(LapError, ValueError):
    """A configuration value or key is wrong."""


class PhotoError(LapError):
    """A photo cannot be used.  ``path`` names it and ``problem`` says why."""

    def __init__(self, path, problem: str):
        self.path = str(path) if path is not None else "<array>"
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class NoFaceError(PhotoError):
    """No face was found in a photo."""


class WeightsError(LapError):
    """A weights file is missing, corrupt, or of another format version."""


class CancelledError(LapError):
    """A job was cancelled through its cancel event."""
