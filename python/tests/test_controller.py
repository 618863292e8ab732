"""gfm_va.Controller is the firmware's Controller<f32>, bit for bit: the
same script of commands and measurements is played through the Python
binding and through ``gfm-va-replay`` (the Rust controller driven from
Rust, python/replay), and every output and telemetry bit compared."""

import math
import subprocess

import numpy as np
import pytest

import gfm_va
from conftest import PARAMS

CONVERTER = PARAMS / "converters" / "table-ii-5kw.toml"


def _hex(x: float) -> str:
    return f"{int(np.float32(x).view(np.uint32)):08x}"


def _script(n_ticks: int, seed: int):
    """Commands and f32 measurements: a 50 Hz PCC voltage with noise and a
    current that grows as the converter would deliver it, a power step, a
    feedforward change, a NaN (a trip), a reset and a PLL start."""
    rng = np.random.default_rng(seed)
    c = gfm_va.Controller(CONVERTER)
    v_pk = 81.65  # Table II: 100 V line-line rms
    ts = c.ts_s
    steps = [("enable",)]
    for k in range(n_ticks):
        if k == n_ticks // 5:
            steps.append(("pq", 0.5, 0.2))
        if k == 2 * n_ticks // 5:
            steps.append(("ff", 1500.0))
        if k == 3 * n_ticks // 5:
            steps.append(("ff", math.inf))
        if k == 3 * n_ticks // 4:
            steps += [("tick", [math.nan, 0.0, 0.0], [0.0, 0.0, 0.0], 200.0), ("reset",), ("start",)]
        th = 2 * math.pi * 50.0 * k * ts
        ph = np.array([0.0, -2 * math.pi / 3, 2 * math.pi / 3])
        v = v_pk * np.cos(th + ph) + rng.normal(0.0, 0.5, 3)
        i = 10.0 * min(1.0, k / 500) * np.cos(th + ph - 0.3) + rng.normal(0.0, 0.2, 3)
        vdc = 200.0 + rng.normal(0.0, 1.0)
        steps.append(("tick", np.float32(i).tolist(), np.float32(v).tolist(), float(np.float32(vdc))))
    steps.append(("pq", 5.0, 0.0))  # refused: above the limit
    return steps


def _through_python(steps):
    c = gfm_va.Controller(CONVERTER)
    lines = []
    for s in steps:
        if s[0] in ("enable", "start", "disable", "reset"):
            getattr(c, s[0])()
        elif s[0] in ("pq", "ff"):
            try:
                c.set_power_references(*s[1:]) if s[0] == "pq" else c.set_feedforward(s[1])
                lines.append("ok")
            except gfm_va.ParamError as e:
                lines.append(f"err {e.field}")
        else:
            out = c.tick(*s[1:])
            t = c.telemetry
            f = [_hex(x) for x in (*out.duty, *out.e_ref_dq_v)]
            f += [str(int(out.gates_enabled)), out.status]
            f += [_hex(t[k]) for k in ("theta_rad", "omega_rad_s", "e_pu", "p_pu", "q_pu")]
            for k in ("i_dq_a", "v_dq_v", "i_ref_dq_a", "i_va_dq_a"):
                f += [_hex(t[k].real), _hex(t[k].imag)]
            lines.append(" ".join(f))
    return lines


def _through_rust(replay, steps):
    text = []
    for s in steps:
        if s[0] == "tick":
            text.append("tick " + " ".join(_hex(x) for x in (*s[1], *s[2], s[3])))
        else:
            text.append(" ".join([s[0], *(_hex(x) for x in s[1:])]))
    p = subprocess.run([str(replay), str(CONVERTER)], input="\n".join(text) + "\n",
                       capture_output=True, text=True, check=True)
    return p.stdout.splitlines()


@pytest.mark.parametrize("seed", [1, 2])
def test_controller_is_bit_identical_to_rust_f32(replay, seed):
    steps = _script(4000, seed)
    ours, theirs = _through_python(steps), _through_rust(replay, steps)
    assert len(ours) == len(theirs)
    for k, (a, b) in enumerate(zip(ours, theirs)):
        assert a == b, f"line {k}: python {a!r} != rust {b!r}"
    statuses = {line.split()[6] for line in ours if len(line.split()) > 6}
    # the script reaches the states it means to test
    assert {"running", "fault_non_finite", "synchronising"} <= statuses
    assert ours[-1] == "err p_r_pu"


def test_controller_api():
    c = gfm_va.Controller(CONVERTER)
    assert c.supervisor == "disabled" and c.fault is None
    out = c.tick([0.0] * 3, [81.6, -40.8, -40.8], c.v_dc_v)
    assert out.status == "disabled" and out.duty == (0.5, 0.5, 0.5) and not out.gates_enabled
    c.enable()
    out = c.tick([0.0] * 3, [81.6, -40.8, -40.8], c.v_dc_v)
    assert out.status == "running" and out.gates_enabled
    c.set_power_references(0.4, 0.1)
    assert c.power_references == pytest.approx((0.4, 0.1))
    out = c.tick([1e6, 0.0, 0.0], [81.6, -40.8, -40.8], c.v_dc_v)
    assert out.status.startswith("fault") and c.fault == "fault_overcurrent"
    c.reset()
    assert c.fault is None and c.supervisor == "disabled"
    s = gfm_va.Controller.from_scenario(PARAMS / "scenarios" / "lab-imc-ff150.toml",
                                        set={"converter.f_ff_hz": 300})
    assert s.ts_s == pytest.approx(c.ts_s)
