//! The ride-through envelope as the regression suite: operating point x
//! grid x VA design x event, generated from the axes in
//! `params/envelope/envelope.toml` (`plant_sim::envelope`), each case
//! checked by `hil_tests::events` with [`Expect::RideThroughOrRestart`]:
//! today's ride-through criteria plus no pole slip, plus for unbalanced
//! faults the phase currents at most 1.1 x `i_ref_limit_pu` from 20 ms
//! after the fault starts; a trip only with its physical reason in numbers,
//! and then the firmware's automatic restart bringing P and Q back within
//! the same run. Operating points whose steady state before the event is
//! itself limited are skipped and listed, and so are grid steps whose
//! steady state on the grid after the step is
//! (`Envelope::scenario_after_grid_step`).
//!
//! The default suite runs the rows of [`SUBSET`]; the whole envelope
//! (about 1200 rows) is the ignored test:
//!
//! ```sh
//! cargo test --release -p hil-tests --test envelope -- --ignored --nocapture
//! ```
//!
//! and `plant-sim ride-through-map` draws it (docs/ride-through.md).
//!
//! [`Expect::RideThroughOrRestart`]: hil_tests::events::Expect::RideThroughOrRestart

use hil_tests::check::{assert_all_passed, RowResult};
use hil_tests::events::{run_envelope_row, ENVELOPE_CRITERIA};
use hil_tests::workspace;
use plant_sim::envelope::{limited_steady_state, Envelope, EnvelopeCase};

/// One row of the default subset: design, grid, `(P_r, Q_r)`, event, by
/// their names in the envelope file.
struct Row {
    design: &'static str,
    grid: &'static str,
    p_r_pu: f64,
    q_r_pu: f64,
    event: &'static str,
}

const fn row(
    design: &'static str,
    grid: &'static str,
    p_r_pu: f64,
    q_r_pu: f64,
    event: &'static str,
) -> Row {
    Row {
        design,
        grid,
        p_r_pu,
        q_r_pu,
        event,
    }
}

/// The default suite's rows: every event kind, every grid, both designs,
/// the operating points the firmware rides through today (see
/// docs/ride-through.md for the full map and docs/testing.md for the list).
const SUBSET: &[Row] = &[
    row("imc", "scr18-cg", 0.5, 0.3, "jump+20"),
    row("imc", "scr18-cg", 0.5, 0.3, "jump+40"),
    row("imc", "scr18-cg", 0.0, 0.0, "sag0.0-150ms"),
    row("imc", "scr18-cg", 0.5, 0.3, "sag0.5-500ms"),
    row("imc", "scr18-cg", 0.5, -0.3, "fstep-1Hz"),
    row("imc", "scr18-cg", 0.5, 0.3, "rocof+2"),
    row("imc", "scr18-cg", 0.5, 0.3, "to-scr2"),
    row("imc", "scr18-cg", 0.5, 0.3, "ll-bc-150ms"),
    row("conventional", "scr18-cg", 0.5, 0.0, "slg-a-150ms"),
    row("conventional", "scr18-cg", 0.5, 0.3, "jump+20"),
    row("conventional", "scr18-cg", 0.5, -0.3, "sag0.2-150ms"),
    row("imc", "scr10", 0.9, 0.3, "jump-20"),
    row("conventional", "scr10", 0.5, 0.3, "fstep+1Hz"),
    row("imc", "scr2", 0.5, 0.3, "sag0.5-150ms"),
    row("conventional", "scr2", 0.5, 0.3, "rocof-2"),
    row("imc", "scr2", 0.5, 0.3, "to-scr18"),
];

fn envelope() -> Envelope {
    let path = workspace::root().join("params/envelope/envelope.toml");
    Envelope::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn find(env: &Envelope, r: &Row) -> EnvelopeCase {
    let pos = |names: Vec<&str>, name: &str| {
        names
            .iter()
            .position(|n| *n == name)
            .unwrap_or_else(|| panic!("no {name:?} in the envelope (known: {names:?})"))
    };
    let c = EnvelopeCase {
        design: pos(env.designs.iter().map(String::as_str).collect(), r.design),
        grid: pos(env.grids.iter().map(|g| g.name.as_str()).collect(), r.grid),
        op: env
            .operating_points
            .iter()
            .position(|&op| op == (r.p_r_pu, r.q_r_pu))
            .unwrap_or_else(|| panic!("no operating point P {} Q {}", r.p_r_pu, r.q_r_pu)),
        event: pos(
            env.events.iter().map(|e| e.name.as_str()).collect(),
            r.event,
        ),
    };
    assert!(
        env.cases().contains(&c),
        "{} is not a case",
        env.case_name(&c)
    );
    c
}

/// Runs `cases`; prints the report and the skipped operating points.
fn run(env: &Envelope, cases: &[EnvelopeCase]) -> Vec<RowResult> {
    let mut rows = Vec::new();
    let mut skipped = Vec::new();
    let mut skipped_steps = Vec::new();
    for c in cases {
        let name = env.case_name(c);
        let scenario = env.scenario(c).unwrap_or_else(|e| panic!("{name}: {e}"));
        let after = env
            .scenario_after_grid_step(c)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        if let Some(after) = after {
            if limited_steady_state(&after).unwrap_or_else(|e| panic!("{name}: {e}")) {
                skipped_steps.push(name);
                continue;
            }
        }
        match run_envelope_row(&name, scenario, &ENVELOPE_CRITERIA) {
            Some(r) => rows.push(r),
            None => {
                // Listed per operating point: design/grid/P..-Q..
                let op = name.rsplit_once('/').map_or(name.as_str(), |(op, _)| op);
                if skipped.last().is_none_or(|s: &String| s != op) {
                    skipped.push(op.to_owned());
                }
            }
        }
    }
    if !skipped.is_empty() {
        println!(
            "skipped, steady state itself limited ({} operating points): {}",
            skipped.len(),
            skipped.join(", ")
        );
    }
    if !skipped_steps.is_empty() {
        println!(
            "skipped, grid step whose steady state on the grid after the step is itself limited ({} cases): {}",
            skipped_steps.len(),
            skipped_steps.join(", ")
        );
    }
    rows
}

#[test]
fn envelope_subset_is_ridden_through() {
    let env = envelope();
    let cases: Vec<EnvelopeCase> = SUBSET.iter().map(|r| find(&env, r)).collect();
    let rows = run(&env, &cases);
    assert_eq!(rows.len(), cases.len(), "a subset row was skipped");
    assert_all_passed("ride-through envelope (default subset)", &rows);
}

#[test]
#[ignore = "the whole envelope, about 1200 runs: cargo test --release -p hil-tests --test envelope -- --ignored --nocapture"]
fn whole_envelope_is_ridden_through() {
    let env = envelope();
    let rows = run(&env, &env.cases());
    assert_all_passed("ride-through envelope", &rows);
}
