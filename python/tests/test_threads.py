"""The GIL is released during simulations: cases run on threads give the
results of the same cases run one after the other (the speed-up itself is
measured by examples/time_table_i.py, not asserted here)."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np

import gfm_va
from conftest import scenario

CASES = [
    (scenario("sim-imc-ff50.toml"), {"run.duration_s": 2.5, "events[1].t_s": 2.25}),
    (scenario("sim-imc-ff50.toml"), {"run.duration_s": 2.5, "events[1].t_s": 2.25, "grid.scr": 10}),
    (scenario("sim-conv-ff1500.toml"), {"run.duration_s": 2.5, "events[1].t_s": 2.25}),
    (scenario("sim-conv-ff50.toml"), {"run.duration_s": 2.5, "events[1].t_s": 2.25, "converter.f_ff_hz": 150}),
]


def _case(c):
    path, sets = c
    r = gfm_va.run(path, set=sets)
    r.summary.pop("wall_s")
    return r


def test_runs_on_threads_equal_runs_in_sequence():
    sequential = [_case(c) for c in CASES]
    with ThreadPoolExecutor(max_workers=len(CASES)) as pool:
        threaded = list(pool.map(_case, CASES))
    for a, b in zip(sequential, threaded):
        assert a.summary == b.summary
        for name in a.columns:
            np.testing.assert_array_equal(a.columns[name], b.columns[name])


def test_analyses_on_threads_equal_analyses_in_sequence():
    paths = [scenario("sim-conv-ff1500.toml"), scenario("sim-imc-ff1500.toml")]
    sequential = [gfm_va.stability(p) for p in paths]
    with ThreadPoolExecutor(max_workers=2) as pool:
        threaded = list(pool.map(gfm_va.stability, paths))
    for a, b in zip(sequential, threaded):
        for ca, cb in zip(a["cases"], b["cases"]):
            np.testing.assert_array_equal(ca.pop("eigenvalues"), cb.pop("eigenvalues"))
            assert ca == cb
