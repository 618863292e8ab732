"""Errors as Python exceptions carrying the file and the field path."""

import pytest

import gfm_va
from conftest import PARAMS, scenario

FF50 = scenario("sim-imc-ff50.toml")


def test_an_override_refused_names_the_file_and_the_field():
    with pytest.raises(gfm_va.ScenarioError) as e:
        gfm_va.run(FF50, set={"converter.l_f_pu": -0.1})
    assert e.value.field == "converter.l_f_pu"
    assert e.value.file == str(FF50)
    assert e.value.kind == "invalid"
    assert "positive" in e.value.reason
    assert isinstance(e.value, ValueError) and isinstance(e.value, gfm_va.Error)


def test_an_unknown_key_is_refused():
    with pytest.raises(gfm_va.ScenarioError) as e:
        gfm_va.stability(FF50, set={"grid.no_such_field": 1})
    assert e.value.file == str(FF50)
    assert "no_such_field" in str(e.value)


def test_a_missing_file_is_an_io_error():
    with pytest.raises(gfm_va.ScenarioError) as e:
        gfm_va.admittance(PARAMS / "scenarios" / "missing.toml", "analytic")
    assert e.value.kind == "io" and e.value.field is None
    assert e.value.file.endswith("missing.toml")


def test_a_bad_file_inside_names_that_file(tmp_path):
    conv = tmp_path / "conv.toml"
    conv.write_text((PARAMS / "converters" / "table-i.toml").read_text().replace(
        "f_ireg_hz = 200.0", "f_ireg_hz = -5.0"))
    scen = tmp_path / "s.toml"
    scen.write_text(FF50.read_text().replace('"../converters/table-i.toml"', '"conv.toml"'))
    with pytest.raises(gfm_va.ScenarioError) as e:
        gfm_va.run(scen)
    assert e.value.field is not None and "f_ireg_hz" in e.value.field
    assert "conv.toml" in e.value.file or "s.toml" in e.value.file


def test_arguments_are_checked_by_name():
    with pytest.raises(gfm_va.ScenarioError) as e:
        gfm_va.admittance(FF50, "linearised", f_hz=[10.0, 2500.0])
    assert e.value.field == "f_hz"
    with pytest.raises(gfm_va.ScenarioError) as e:
        gfm_va.admittance(FF50, "exact")
    assert e.value.field == "method"
    with pytest.raises(gfm_va.ScenarioError) as e:
        gfm_va.run(FF50, decimate=0)
    assert e.value.field == "decimate"
    with pytest.raises(TypeError):
        gfm_va.run(FF50, set={"grid.scr": object()})


def test_the_controller_refuses_a_feedforward_above_nyquist():
    c = gfm_va.Controller(PARAMS / "converters" / "table-i.toml")
    with pytest.raises(gfm_va.ParamError) as e:
        c.set_feedforward(2500.0)
    assert e.value.field == "f_ff_hz" and e.value.value == 2500.0
    assert e.value.file.endswith("table-i.toml")


def test_a_sweep_spec_refused_is_a_sweep_error(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text('base = "x.toml"\ncombine = "sideways"\n[[axes]]\nkey = "grid.scr"\nvalues = [2.0]\n')
    with pytest.raises(gfm_va.SweepError) as e:
        gfm_va.sweep(spec)
    assert "combine" in str(e.value) and e.value.file == str(spec)
