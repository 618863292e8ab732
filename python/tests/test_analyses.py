"""gfm_va.admittance, stability and sweep against the CLI's outputs."""

import numpy as np
import pytest

import gfm_va
from conftest import PARAMS, scenario

FF1500 = scenario("sim-conv-ff1500.toml")


def _cli_admittance(cli, tmp_path, path, *args):
    out = tmp_path / "y.csv"
    p = cli("admittance", path, "--out", out, *args)
    assert p.returncode == 0, p.stderr
    t = np.genfromtxt(out, delimiter=",", names=True)
    y = np.empty((len(t), 2, 2), dtype=complex)
    for (r, c), name in {(0, 0): "ydd", (0, 1): "ydq", (1, 0): "yqd", (1, 1): "yqq"}.items():
        y[:, r, c] = t[name + "_re"] + 1j * t[name + "_im"]
    return t["f_hz"], y, t["lambda_min"]


@pytest.mark.parametrize("method,extra", [
    ("analytic", {}),
    ("analytic", {"loops": "inner", "tau_d_s": 0.0}),
    ("linearised", {}),
])
def test_admittance_equals_the_clis_csv(cli, tmp_path, method, extra):
    cli_args = ["--method", method, "--points", "25", "--f-min", "2", "--f-max", "1800"]
    if "loops" in extra:
        cli_args += ["--loops", extra["loops"], "--tau-d", str(extra["tau_d_s"])]
    f_cli, y_cli, lam_cli = _cli_admittance(cli, tmp_path, FF1500, *cli_args)
    f, y = gfm_va.admittance(FF1500, method, f_hz=f_cli, **extra)
    res = gfm_va.admittance(FF1500, method, f_hz=f_cli, **extra)
    assert y.shape == (25, 2, 2) and y.dtype == np.complex128
    np.testing.assert_array_equal(f, f_cli)
    np.testing.assert_array_equal(y, y_cli)
    np.testing.assert_array_equal(res.lambda_min, lam_cli)


def test_admittance_lambda_min_is_the_hermitian_parts_least_eigenvalue():
    res = gfm_va.admittance(FF1500, "analytic", f_hz=np.geomspace(1, 2000, 30))
    herm = 0.5 * (res.y + np.conj(np.swapaxes(res.y, 1, 2)))
    np.testing.assert_allclose(res.lambda_min, np.linalg.eigvalsh(herm)[:, 0],
                               rtol=1e-9, atol=1e-12)


def test_admittance_default_band_is_the_clis():
    f, y = gfm_va.admittance(FF1500, "linearised")
    assert len(f) == 100 and f[0] == 1.0 and f[-1] == pytest.approx(0.95 * 2000)


def test_stability_equals_the_clis_json(cli):
    ours = gfm_va.stability(FF1500, set={"grid.scr": 12})
    theirs = cli.json("stability", FF1500, "--json", "--set", "grid.scr=12")
    assert len(ours["cases"]) == len(theirs["cases"])
    for a, b in zip(ours["cases"], theirs["cases"]):
        z = a.pop("eigenvalues")
        assert a == b
        assert z.dtype == np.complex128
        assert np.max(np.abs(z)) == b["eigen"]["max_abs_z"]
        assert (np.abs(z) > 1).sum() == b["eigen"]["unstable_modes"]
    assert ours["all_agree"] == theirs["all_agree"]


def test_stability_per_feedforward_of_the_step_scenario():
    """Fig. destab_ap1's two feedforwards: 50 Hz stable, 1500 Hz unstable."""
    s = gfm_va.stability(scenario("sim-conv-ff-step.toml"))
    verdicts = {c["f_ff_hz"]: c["eigen"]["stable"] for c in s["cases"]}
    assert verdicts == {50.0: True, 1500.0: False}
    assert s["stable"] is False


SPEC = """
base = "{base}"
combine = "product"
nyquist = true

[[axes]]
key = "converter.va"
values = ["conventional", "imc"]

[[axes]]
key = "converter.f_ff_hz"
values = [50.0, 1500.0, 3000.0]
"""


def test_sweep_returns_the_clis_table(cli, tmp_path):
    spec = tmp_path / "small.toml"
    spec.write_text(SPEC.format(base=(PARAMS / "scenarios" / "sim-imc-ff50.toml").as_posix()))
    table = gfm_va.sweep(spec, jobs=2)
    assert table.spec == "small" and len(table) == 6
    p = cli("sweep", spec, "--out", tmp_path / "out")
    assert p.returncode == 0, p.stderr
    pd = pytest.importorskip("pandas")
    theirs = pd.read_csv(tmp_path / "out" / "small.csv", keep_default_na=False, na_values=[""])
    ours = table.to_pandas()
    assert list(ours.columns) == list(theirs.columns)
    for name in theirs.columns:
        a, b = ours[name].to_numpy(), theirs[name].to_numpy()
        if a.dtype.kind == "f":
            np.testing.assert_array_equal(a, b.astype(float), err_msg=name)
        else:
            assert [None if _missing(x) else x for x in a] == \
                   [None if _missing(x) else x for x in b], name
    # f_ff = 3000 Hz is above f_s/2 = 2000 Hz: the case reports the error
    err = table.columns["error"]
    assert all(e is not None for e, f in zip(err, table.columns["converter.f_ff_hz"]) if f == 3000.0)


def _missing(x):
    return x is None or (isinstance(x, float) and np.isnan(x))
