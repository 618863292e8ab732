"""The exceptions of gfm_va. The native module raises them (see src/errors.rs);
each carries the file and, when the error is about one field, its key path."""

from __future__ import annotations

from typing import Optional


class Error(Exception):
    """Base class of every error gfm_va raises.

    Attributes: ``file`` (the file the problem is in, or None), ``field``
    (its key path, e.g. ``converter.l_f_pu`` or ``events[1].t_s``, or None)
    and ``reason`` (why, without the file and field).
    """

    def __init__(self, message: str, file: Optional[str] = None,
                 field: Optional[str] = None, reason: Optional[str] = None):
        super().__init__(message)
        self.file = file
        self.field = field
        self.reason = reason if reason is not None else message


class ScenarioError(Error, ValueError):
    """A scenario or converter file (or a ``set`` override) that is refused:
    unreadable (``kind == "io"``), not valid TOML or an unknown, missing or
    mistyped field (``"syntax"``), or a value that makes no sense
    (``"invalid"``)."""

    def __init__(self, message, file=None, field=None, reason=None, kind=None):
        super().__init__(message, file, field, reason)
        self.kind = kind


class ParamError(Error, ValueError):
    """A controller parameter refused by the firmware: ``field`` is its name
    as in the TOML files (``f_ff_hz``, ``p_r_pu``), ``value`` the value."""

    def __init__(self, message, file=None, field=None, reason=None, value=None):
        super().__init__(message, file, field, reason)
        self.value = value


class SweepError(Error, ValueError):
    """A sweep spec that is refused: ``file`` is the spec, ``field`` the key
    path (``axes[0]``, ``band_hz``, ``map.z``) when the error is about one
    field, or None for a TOML error (its message names the line)."""


class SimulationError(Error, RuntimeError):
    """A run or an analysis that failed on valid input: the engine refused an
    event, a measured loop did not settle, no periodic steady state."""
