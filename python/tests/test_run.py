"""gfm_va.run against ``plant-sim run --json`` and its CSV."""

import numpy as np
import pytest

import gfm_va
from conftest import scenario

# The main job, Fig. destab_ap1: conventional VA, f_ff 50 -> 1500 Hz at 4 s.
STEP = scenario("sim-conv-ff-step.toml")


def _without_run_facts(summary):
    """The summary without what differs between two runs of the same case:
    the wall time and the files written."""
    return {k: v for k, v in summary.items() if k not in ("wall_s", "outputs")}


def _cli_run(cli, path, tmp_path, *extra):
    out = cli.json("run", path, "--json", "--out", tmp_path, *extra)
    csv = np.genfromtxt(out["outputs"]["csv"], delimiter=",", names=True, dtype=None,
                        encoding="utf-8")
    return out, csv


@pytest.fixture(scope="module")
def step_run():
    return gfm_va.run(STEP)


def test_summary_equals_the_clis(cli, tmp_path, step_run):
    out, _ = _cli_run(cli, STEP, tmp_path)
    assert _without_run_facts(step_run.summary) == _without_run_facts(out)
    assert step_run.summary["wall_s"] > 0


def test_every_csv_column_is_there_with_the_clis_numbers(cli, tmp_path, step_run):
    _, csv = _cli_run(cli, STEP, tmp_path)
    assert list(step_run.columns) == list(csv.dtype.names)
    for name in csv.dtype.names:
        ours = step_run.columns[name]
        assert len(ours) == len(csv), name
        if name == "status":
            assert list(ours) == list(csv[name]), name
        else:
            assert ours.dtype == np.float64
            # the CSV holds the shortest decimal that reads back to the same f64
            np.testing.assert_array_equal(ours, csv[name], err_msg=name)


def test_the_main_job_shows_the_papers_destabilisation(step_run):
    """Fig. destab_ap1: stable with f_ff = 50 Hz, unstable after the step to
    1500 Hz (the verdicts are the engine's, estimated from the signal)."""
    segs = step_run.summary["segments"]
    before = [s for s in segs if s["t_end_s"] <= 4.0 + 1e-9]
    after = [s for s in segs if s["t_start_s"] >= 4.0 - 1e-9]
    assert before and after
    assert all(s["stable"] for s in before)
    assert not after[-1]["stable"]


def test_overrides_are_the_clis_set(cli, tmp_path):
    path = scenario("sim-imc-ff50.toml")
    sets = {"converter.f_ff_hz": 1500, "grid.scr": 10, "run.duration_s": 2.5,
            "events[1].t_s": 2.25}
    ours = gfm_va.run(path, set=sets)
    args = [a for k, v in sets.items() for a in ("--set", f"{k}={v}")]
    out, csv = _cli_run(cli, path, tmp_path, *args)
    assert _without_run_facts(ours.summary) == _without_run_facts(out)
    np.testing.assert_array_equal(ours.columns["i_d_pu"], csv["i_d_pu"])
    assert ours.columns["f_ff_hz"][0] == 1500.0


def test_decimate_and_duration_are_the_clis(cli, tmp_path):
    path = scenario("sim-imc-ff50.toml")
    ours = gfm_va.run(path, duration_s=4.5, decimate=7)
    out, csv = _cli_run(cli, path, tmp_path, "--duration", "4.5", "--decimate", "7")
    assert _without_run_facts(ours.summary) == _without_run_facts(out)
    np.testing.assert_array_equal(ours.columns["t_s"], csv["t_s"])


def test_to_pandas_holds_the_columns(step_run):
    pd = pytest.importorskip("pandas")
    df = step_run.to_pandas()
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == list(step_run.columns)
    np.testing.assert_array_equal(df["v_q_pu"].to_numpy(), step_run.columns["v_q_pu"])
