//! `plant-sim ride-through-map`: every case of the ride-through envelope,
//! run in parallel, as one figure and one CSV per VA design and grid.

use super::{fail, progress_bar, report_failures, WorkError, EXIT_BAD_INPUT, EXIT_FAILED};
use plant_sim::envelope::{run_case, CaseResult, Envelope, Outcome, CRITERIA};
use plant_sim::render::{draw_outcome_map, OutcomeMap};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Map the large-signal ride-through of the firmware: operating point
/// against event severity, per VA design and grid.
///
/// Every case is one closed-loop run (the firmware's f32 controller on the
/// averaged plant, as `plant-sim run`): a grid (SCR 18 + C_g, SCR 10,
/// SCR 2: a base scenario each under params/envelope/), a VA design, an
/// operating point (P_r in {0, 0.5, 0.9, 1} x Q_r in {-0.3, 0, 0.3} pu),
/// and one event at t = 2 s (phase jumps, symmetrical sags, single-phase
/// and phase-to-phase faults, frequency steps, RoCoF, a grid-strength
/// step), all read from params/envelope/envelope.toml. Cases run in
/// parallel (one per core; RAYON_NUM_THREADS sets how many).
///
/// Each cell is coloured by what happened:
///
///   ridden_through        no trip, no pole slip, |i_r| within its limit, the
///                         phase currents below the trip level (and, under an
///                         unbalanced fault, at most 1.1 x i_ref_limit_pu from
///                         20 ms after it starts), P and Q back within 2 % of
///                         their references within 2 s of the event's end and
///                         still there at the end of the run
///   restarted             tripped, and P, Q back within 2 % by the end of the
///                         run (an automatic restart)
///   slipped               no trip, but the angle from the grid source to the
///                         controller's frame passed through +-180 deg
///   tripped               tripped and not back
///   not_recovered         none of the above: P, Q not back in time, or a
///                         current bound exceeded
///   limited_steady_state  the steady state before the event (for a grid
///                         step: the one on the grid after the step) is
///                         itself current- or voltage-limited: not a case
///
/// Writes, in DIR, for each design and grid: map-DESIGN-GRID.png, .svg and
/// .csv (one row per case: operating point, event, outcome, peak phase
/// current, peak |i_r|, recovery time, pole slips, trip), and
/// shares.csv: per design and grid, the share of cases ridden through
/// (of those not skipped for a limited steady state).
#[derive(Debug, clap::Args)]
#[command(after_long_help = "\
Examples:

  cargo run --release -p plant-sim -- ride-through-map --out out/ride-through
  cargo run --release -p plant-sim -- ride-through-map --design imc --grid scr18-cg --event jump+40,sag0.0-150ms

The full map is 1200 runs of 4.5-5 s of Table I (about 5 min on 2 cores).

Exit status: 0 every case ran (whatever its outcome), 1 a case could not be run or a
file not written, 2 bad command line or envelope file.")]
pub struct RideThroughMapArgs {
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR", default_value = "out/ride-through")]
    pub out: PathBuf,

    /// The envelope file (axes and event set).
    #[arg(
        long,
        value_name = "FILE",
        default_value = "params/envelope/envelope.toml"
    )]
    pub envelope: PathBuf,

    /// Only these designs (comma-separated: conventional, imc).
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    pub design: Vec<String>,

    /// Only these grids (comma-separated names from the envelope file).
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    pub grid: Vec<String>,

    /// Only these events (comma-separated names from the envelope file).
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    pub event: Vec<String>,
}

fn chosen(filter: &[String], name: &str) -> bool {
    filter.is_empty() || filter.iter().any(|f| f == name)
}

/// Runs the subcommand; returns the exit code.
pub fn main(args: &RideThroughMapArgs) -> ExitCode {
    let started = Instant::now();
    let env = match Envelope::load(&args.envelope) {
        Ok(e) => e,
        Err(e) => return fail(EXIT_BAD_INPUT, e),
    };
    for (filter, names, what) in [
        (&args.design, env.designs.clone(), "design"),
        (
            &args.grid,
            env.grids.iter().map(|g| g.name.clone()).collect(),
            "grid",
        ),
        (
            &args.event,
            env.events.iter().map(|e| e.name.clone()).collect(),
            "event",
        ),
    ] {
        if let Some(bad) = filter.iter().find(|f| !names.contains(f)) {
            return fail(
                EXIT_BAD_INPUT,
                format!("unknown {what} {bad:?}; known: {}", names.join(", ")),
            );
        }
    }
    let cases: Vec<_> = env
        .cases()
        .into_iter()
        .filter(|c| {
            chosen(&args.design, &env.designs[c.design])
                && chosen(&args.grid, &env.grids[c.grid].name)
                && chosen(&args.event, &env.events[c.event].name)
        })
        .collect();
    if let Err(e) = std::fs::create_dir_all(&args.out) {
        return fail(EXIT_FAILED, format!("{}: {e}", args.out.display()));
    }

    let bar = progress_bar(
        cases.len() as u64,
        "ride-through-map [{elapsed_precise}] {wide_bar} {pos}/{len} cases, ETA {eta} {msg}",
    );
    let results: Vec<Result<CaseResult, WorkError>> = cases
        .par_iter()
        .map(|c| {
            let r = run_case(&env, c, &CRITERIA).map_err(|source| WorkError::Case {
                case: env.case_name(c),
                source,
            });
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let (done, failed) = report_failures(results);

    let mut shares = String::from(
        "design,grid,cases,limited_steady_state,ridden_through,restarted,slipped,tripped,not_recovered,share_ridden_through\n",
    );
    for design in &env.designs {
        for grid in &env.grids {
            let mine: Vec<&CaseResult> = done
                .iter()
                .filter(|r| &r.design == design && r.grid == grid.name)
                .collect();
            if mine.is_empty() {
                continue;
            }
            let id = format!("map-{design}-{}", grid.name);
            let csv = args.out.join(format!("{id}.csv"));
            if let Err(e) = std::fs::write(&csv, case_csv(&mine)) {
                return fail(EXIT_FAILED, format!("{}: {e}", csv.display()));
            }
            let map = outcome_map(&env, &id, design, &grid.label, &mine);
            if let Err(e) = draw_outcome_map(&map, &args.out) {
                return fail(EXIT_FAILED, e);
            }
            let count = |o: Outcome| mine.iter().filter(|r| r.outcome == o).count();
            let skipped = count(Outcome::LimitedSteadyState);
            let judged = mine.len() - skipped;
            let share = if judged > 0 {
                count(Outcome::RiddenThrough) as f64 / judged as f64
            } else {
                f64::NAN
            };
            let _ = writeln!(
                shares,
                "{design},{},{},{skipped},{},{},{},{},{},{share:.4}",
                grid.name,
                mine.len(),
                count(Outcome::RiddenThrough),
                count(Outcome::Restarted),
                count(Outcome::Slipped),
                count(Outcome::Tripped),
                count(Outcome::NotRecovered),
            );
            println!(
                "  {design:<12} {:<14} {:>5.1} % ridden through ({} of {judged}; {skipped} skipped: limited steady state)  {}",
                grid.label,
                100.0 * share,
                count(Outcome::RiddenThrough),
                csv.display()
            );
        }
    }
    let shares_csv = args.out.join("shares.csv");
    if let Err(e) = std::fs::write(&shares_csv, shares) {
        return fail(EXIT_FAILED, format!("{}: {e}", shares_csv.display()));
    }
    let skipped_ops: std::collections::BTreeSet<String> = done
        .iter()
        .filter(|r| r.outcome == Outcome::LimitedSteadyState && !r.limited_after_grid_step)
        .map(|r| format!("{} {} P {} Q {}", r.design, r.grid, r.p_r_pu, r.q_r_pu))
        .collect();
    if !skipped_ops.is_empty() {
        println!(
            "  skipped (steady state itself limited): {}",
            skipped_ops.into_iter().collect::<Vec<_>>().join("; ")
        );
    }
    let skipped_steps: Vec<String> = done
        .iter()
        .filter(|r| r.limited_after_grid_step)
        .map(|r| r.name.clone())
        .collect();
    if !skipped_steps.is_empty() {
        println!(
            "  skipped (grid step: steady state on the grid after the step itself limited): {}",
            skipped_steps.join("; ")
        );
    }
    println!(
        "  {} cases in {:.1} s wall on {} threads; wrote {}",
        done.len(),
        started.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
        shares_csv.display()
    );
    if failed {
        ExitCode::from(EXIT_FAILED)
    } else {
        ExitCode::SUCCESS
    }
}

fn opt(x: Option<f64>) -> String {
    x.map_or_else(String::new, |v| format!("{v}"))
}

fn case_csv(rows: &[&CaseResult]) -> String {
    let mut s = String::from(
        "p_r_pu,q_r_pu,event,group,severity,outcome,peak_i_abc_pu,peak_i_abc_unbalanced_pu,peak_i_ref_pu,recovery_s,pole_slips,trip_s,trip_kind\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{:.4},{},{:.4},{},{},{},{}",
            r.p_r_pu,
            r.q_r_pu,
            r.event,
            r.group,
            r.severity,
            r.outcome,
            r.peak_i_abc_pu,
            opt(r.peak_i_abc_unbalanced_pu.map(|x| (x * 1e4).round() / 1e4)),
            r.peak_i_ref_pu,
            opt(r.recovery_s.map(|x| (x * 1e4).round() / 1e4)),
            r.pole_slips,
            opt(r.trip_s),
            r.trip_kind.as_deref().unwrap_or("")
        );
    }
    s
}

fn outcome_map(
    env: &Envelope,
    id: &str,
    design: &str,
    grid: &str,
    rows: &[&CaseResult],
) -> OutcomeMap {
    let ops = &env.operating_points;
    let events: Vec<_> = env
        .events
        .iter()
        .filter(|e| rows.iter().any(|r| r.event == e.name))
        .collect();
    let cells = ops
        .iter()
        .map(|&(p, q)| {
            events
                .iter()
                .map(|e| {
                    rows.iter()
                        .find(|r| r.event == e.name && r.p_r_pu == p && r.q_r_pu == q)
                        .map(|r| r.outcome)
                })
                .collect()
        })
        .collect();
    OutcomeMap {
        id: id.to_owned(),
        title: format!("Ride-through: Table I, {design} VA, {grid}"),
        rows: ops.iter().map(|(p, q)| format!("P {p}, Q {q}")).collect(),
        columns: events
            .iter()
            .map(|e| (e.group.clone(), e.severity.clone()))
            .collect(),
        cells,
    }
}
