"""gfm_va: the simulator, the analyses and the firmware controller of gfm-va
from Python.

- :func:`run` runs a scenario in the time domain (the ``plant-sim run``
  engine): the ``run --json`` summary and every column of the CSV as numpy
  arrays.
- :func:`admittance` gives the converter's dq admittance Y (analytic,
  linearised or measured) and lambda_min of eq. (lamda).
- :func:`stability` gives the eigenvalues of the implemented loop and the
  eigenvalue and Nyquist verdicts.
- :func:`sweep` runs a sweep spec and returns its table.
- :class:`Controller` is the firmware controller itself (f32, bit-identical
  to the Rust ``gfm_firmware::Controller<f32>``).

Every function takes ``set``, a dict of overrides by the key paths of the
CLI's ``--set`` (``{"converter.f_ff_hz": 1500, "grid.scr": 10}``). The
simulations release the GIL: threads run cases in parallel. Errors are
:class:`Error` subclasses that carry the file and the field path.
See docs/python.md.
"""

from __future__ import annotations

import json
from typing import Any, Dict, Mapping, Optional, Sequence

import numpy as np

from . import _native
from ._errors import Error, ParamError, ScenarioError, SimulationError, SweepError
from ._native import Controller, TickOutput

__all__ = [
    "run", "admittance", "stability", "sweep", "Controller", "TickOutput",
    "RunResult", "AdmittanceResult", "SweepTable",
    "Error", "ScenarioError", "ParamError", "SweepError", "SimulationError",
]


def _columns(raw) -> Dict[str, np.ndarray]:
    """Native (name, kind, payload) triples -> numpy arrays: float64 from
    little-endian bytes, int64 from bytes, everything else (status, text,
    nullable booleans) from a list."""
    out: Dict[str, np.ndarray] = {}
    for name, kind, payload in raw:
        if kind == "f64":
            out[name] = np.frombuffer(payload, dtype="<f8").copy()
        elif kind == "i64":
            out[name] = np.frombuffer(payload, dtype="<i8").copy()
        elif kind == "bool":
            out[name] = np.array(payload, dtype=bool)
        else:
            out[name] = np.array(payload, dtype=object)
    return out


class _Columns:
    """A dict of equally long columns, with a pandas view."""

    columns: Dict[str, np.ndarray]

    def to_pandas(self):
        """The columns as a ``pandas.DataFrame`` (pandas must be installed)."""
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - depends on the venv
            raise ImportError("to_pandas() needs pandas: pip install pandas") from e
        return pd.DataFrame(self.columns)


class RunResult(_Columns):
    """The result of :func:`run`.

    ``summary``: the dict ``plant-sim run --json`` prints (without its
    ``outputs``, as nothing is written); ``columns``: the CSV's columns by
    name (``t_s``, ``i_d_pu``, ..., ``status``), numpy arrays.
    """

    def __init__(self, summary: Dict[str, Any], columns: Dict[str, np.ndarray]):
        self.summary = summary
        self.columns = columns

    def __repr__(self) -> str:
        n = len(self.columns.get("t_s", ()))
        return f"RunResult(scenario={self.summary.get('scenario')!r}, rows={n})"


def run(path, set: Optional[Mapping[str, Any]] = None, *,
        duration_s: Optional[float] = None, decimate: int = 1,
        f64: bool = False) -> RunResult:
    """Runs a scenario in the time domain, as ``plant-sim run PATH --json``.

    ``set``: overrides by key path (the CLI's ``--set``); ``duration_s``
    replaces ``run.duration_s`` (``--duration``); ``decimate`` keeps every
    N-th control period in the columns (``--decimate``; the summary always
    uses every period); ``f64`` runs the controller in double precision
    (``--f64``). Raises :class:`ScenarioError` for a refused file or
    override, :class:`SimulationError` when the run itself fails.
    """
    summary, cols = _native.run(path, _set_list(set), duration_s, decimate, f64)
    return RunResult(json.loads(summary), _columns(cols))


class AdmittanceResult:
    """The result of :func:`admittance`: ``f_hz`` (n,) in the dq frame,
    ``y`` (n, 2, 2) complex per unit (Y Z_base, rows d, q), ``lambda_min``
    (n,) of eq. (lamda). Unpacks as ``f_hz, Y = result``."""

    def __init__(self, f_hz: np.ndarray, y: np.ndarray, lambda_min: np.ndarray):
        self.f_hz = f_hz
        self.y = y
        self.lambda_min = lambda_min

    def __iter__(self):
        return iter((self.f_hz, self.y))

    def __repr__(self) -> str:
        return f"AdmittanceResult({len(self.f_hz)} frequencies)"


def admittance(path, method: str = "linearised", f_hz: Optional[Sequence[float]] = None,
               set: Optional[Mapping[str, Any]] = None, *, loops: str = "outer",
               tau_d_s: Optional[float] = None, f_ff_hz: Optional[float] = None,
               without_cg: bool = False, amplitude_pu: float = 0.01,
               multitone: bool = False, f64: Optional[bool] = None) -> AdmittanceResult:
    """The converter's dq admittance of a scenario, as ``plant-sim
    admittance``: ``method`` is ``"analytic"``, ``"linearised"`` or
    ``"measured"``; ``f_hz`` the frequencies in the dq frame (default: 100
    log-spaced from 1 Hz to 2 kHz, for the sampled methods at most
    0.95 f_s/2). The other arguments are the CLI's options of the same
    names. Returns an :class:`AdmittanceResult` (``f_hz, Y = ...``,
    ``.lambda_min``).
    """
    f = None if f_hz is None else np.ascontiguousarray(f_hz, dtype=np.float64).ravel()
    options = dict(loops=loops, tau_d_s=tau_d_s, f_ff_hz=f_ff_hz, without_cg=without_cg,
                   amplitude_pu=amplitude_pu, multitone=multitone, f64=f64)
    fb, yb, lb = _native.admittance(
        path, method, None if f is None else f.tobytes(), _set_list(set), options)
    f_out = np.frombuffer(fb, dtype="<f8").copy()
    y = np.frombuffer(yb, dtype="<c16").copy().reshape(len(f_out), 2, 2)
    return AdmittanceResult(f_out, y, np.frombuffer(lb, dtype="<f8").copy())


def stability(path, set: Optional[Mapping[str, Any]] = None, *,
              f_ff_hz: Optional[float] = None, without_cg: bool = False) -> Dict[str, Any]:
    """Small-signal stability of a scenario's closed loop, as ``plant-sim
    stability PATH --json``: the same dict, in which each case also holds
    ``eigenvalues``, every eigenvalue z of the linearised one-period map
    (f64 controller) as a complex numpy array, largest |z| first. A case is
    stable iff every |z| < 1 (``case["eigen"]["stable"]``); the dict's
    ``stable`` is True iff every case is.
    """
    out = json.loads(_native.stability(path, _set_list(set), f_ff_hz, without_cg))
    for case in out["cases"]:
        z = np.array([complex(m["z_re"], m["z_im"]) for m in case.pop("all_modes")])
        case["eigenvalues"] = z
    out["stable"] = all(c["eigen"]["stable"] for c in out["cases"])
    return out


class SweepTable(_Columns):
    """The table of :func:`sweep`: ``columns`` by name as numpy arrays (one
    row per case; missing values are NaN in float columns, None elsewhere),
    ``spec`` the spec's name."""

    def __init__(self, spec: str, columns: Dict[str, np.ndarray]):
        self.spec = spec
        self.columns = columns

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()), ()))

    def __repr__(self) -> str:
        return f"SweepTable({self.spec!r}, {len(self)} cases)"


def sweep(spec, *, jobs: Optional[int] = None) -> SweepTable:
    """Runs a sweep spec (TOML, docs/sweeps.md) on ``jobs`` threads (default:
    one per core), as ``plant-sim sweep SPEC``; returns its table, the
    columns of the CSV the CLI writes."""
    name, cols = _native.sweep(spec, jobs)
    return SweepTable(name, _columns(cols))


def _set_list(set: Optional[Mapping[str, Any]]):
    if set is None:
        return []
    if not isinstance(set, Mapping):
        raise TypeError("set must be a dict of key path -> value, e.g. {'grid.scr': 10}")
    return [(str(k), v) for k, v in set.items()]
