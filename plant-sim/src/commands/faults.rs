//! `plant-sim faults`: the closed-loop sensor-fault injection campaign
//! ([`plant_sim::faults`]), in parallel, as a table and JSON.

use super::{fail, progress_bar, ArgError, WorkError, EXIT_BAD_INPUT, EXIT_FAILED};
use plant_sim::faults::{cases, run_case, summarise, CaseReport, KINDS};
use rayon::prelude::*;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Inject sensor faults into the measurements the firmware sees, closed
/// loop against the plant, and check that it stays safe and comes back.
///
/// The f32 controller runs against the averaged plant (as `plant-sim run`)
/// for Table I (params/scenarios/sim-imc-ff50.toml) and Table II
/// (lab-imc-ff150.toml), each with the IMC and the conventional VA; --ticks
/// are split evenly over these four and --splits seeds each, run in
/// parallel (RAYON_NUM_THREADS sets how many). The plant is never faulted:
/// only the samples given to the controller. One injection at a time, from
/// t = 1 s; each on one channel (i_a, i_b, i_c, v_a, v_b, v_c, v_dc) drawn at
/// random with a seeded RNG (the same --seed gives the same campaign):
///
///   spike        one tick at +-10 pu of the channel's base (peak phase
///                current or voltage; nominal V_dc)
///   stuck_last   the channel holds its last value for 1-100 ms
///   stuck_zero   the channel reads 0 for 1-100 ms
///   dropout      the whole frame reads 0, or is not updated, for 1-20 ticks
///   gain         the channel scaled by 0.8 or 1.2 for 50-500 ms
///   offset       +-0.05-0.5 pu added to the channel for 50-500 ms
///   bit_flip     one bit (0-31) of the channel's f32 flipped for one tick
///   non_finite   the channel reads NaN, +inf or -inf for one tick
///
/// Detected: the controller leaves Running/Limiting for a fault (the
/// tripping tick, Status::Fault) between the injection's first tick and
/// 20 ms after its last; the latency is counted in ticks from the first
/// faulted sample (0: that sample trips). Recovered: Running/Limiting again,
/// either through the supervisor's automatic restart (Waiting t_restart_s,
/// then Synchronising on the PLL), or, for a latched fault (a non-finite
/// measurement latches by design; so does a trip with the restart budget
/// spent), after the campaign resets the controller 100 ms after the
/// injection (reset, references, start), as an operator would. Not back
/// within 3 s: not recovered (then reset too). The resets are counted by
/// cause (non_finite_measurement, restart_budget, timeout). The next injection follows
/// 10-50 ms after 50 ms of running again.
///
/// Counted on every tick: the ticks in each status; ticks with the gates
/// enabled and a non-finite duty or e_ref, or a duty outside [0, 1]
/// (unsafe_outputs, must be 0); panics (caught per case, must be 0); trips
/// with no injection active (between trials, after the previous one had
/// settled), by the kind of the trial before.
#[derive(Debug, clap::Args)]
#[command(after_long_help = "\
Examples:

  cargo run --release -p plant-sim -- faults
  cargo run --release -p plant-sim -- faults --ticks 1e6 --seed 7 --json out/faults.json

Exit status: 0 the campaign ran with no panic and no unsafe output, 1 it did not
(or a file could not be written), 2 bad command line or scenario.")]
pub struct FaultsArgs {
    /// Ticks in all (over the four scenarios).
    #[arg(long, default_value = "1e7", value_parser = parse_count)]
    pub ticks: u64,

    /// RNG seed (case n uses seed + n).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,

    /// Cases (seeds) per scenario, 1 to 10 000.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub splits: u64,

    /// The scenarios' directory.
    #[arg(long, value_name = "DIR", default_value = "params/scenarios")]
    pub scenarios: PathBuf,

    /// Also write the summary and every trial as JSON here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

fn parse_count(s: &str) -> Result<u64, ArgError> {
    match s.parse::<f64>() {
        Ok(x) if (1.0..=1e12).contains(&x) && x.fract() == 0.0 => Ok(x as u64),
        _ => Err(ArgError {
            given: s.to_owned(),
            expected: "a whole number of ticks in [1, 1e12] (1e7, 250000)",
        }),
    }
}

fn opt3(x: Option<[u64; 3]>) -> String {
    x.map_or("-".into(), |[a, b, c]| format!("{a}/{b}/{c}"))
}

fn opt2(x: Option<[f64; 2]>) -> String {
    x.map_or("-".into(), |[a, b]| format!("{a:.3}/{b:.3}"))
}

/// Runs the subcommand; returns the exit code.
pub fn main(args: &FaultsArgs) -> ExitCode {
    let started = Instant::now();
    let all = match cases(&args.scenarios, args.ticks, args.seed, args.splits) {
        Ok(c) => c,
        Err(e) => return fail(EXIT_BAD_INPUT, e),
    };
    let total: u64 = all.iter().map(|c| c.ticks).sum();
    let bar = progress_bar(
        total,
        "faults [{elapsed_precise}] {wide_bar} {human_pos}/{human_len} ticks, ETA {eta}",
    );
    let results: Vec<Result<CaseReport, WorkError>> = all
        .par_iter()
        .map(|c| {
            run_case(c, &|n| bar.inc(n)).map_err(|e| WorkError::Case {
                case: c.name.clone(),
                source: e.into(),
            })
        })
        .collect();
    bar.finish_and_clear();
    let mut reports = Vec::new();
    for r in results {
        match r {
            Ok(r) => reports.push(r),
            Err(e) => return fail(EXIT_FAILED, e),
        }
    }
    let s = summarise(&reports);

    println!("ticks per status ({} ticks):", s.ticks);
    for (name, n) in &s.status_ticks {
        println!(
            "  {name:<26} {n:>10}  {:>6.2} %",
            100.0 * *n as f64 / s.ticks as f64
        );
    }
    let resets: Vec<String> = s
        .campaign_resets
        .iter()
        .map(|(c, n)| format!("{c} {n}"))
        .collect();
    println!(
        "panics: {}   ticks with gates on and a non-finite or out-of-range output: {}\ncampaign resets: {}",
        s.panics,
        s.unsafe_outputs,
        if resets.is_empty() { "none".into() } else { resets.join(", ") }
    );
    println!();
    println!(
        "{:<11} {:>6} {:>8} {:>8} {:>14} {:>8} {:>8} {:>6} {:>15} {:>15}  trips",
        "kind",
        "inject",
        "detected",
        "missed",
        "latency ticks",
        "restart",
        "reset",
        "stuck",
        "back s (auto)",
        "back s (reset)"
    );
    println!(
        "{:<11} {:>6} {:>8} {:>8} {:>14} {:>8} {:>8} {:>6} {:>15} {:>15}",
        "", "", "", "", "min/med/max", "", "", "", "median/max", "median/max"
    );
    for kind in KINDS {
        let Some(k) = s.kinds.get(kind) else { continue };
        let trips: Vec<String> = k.trips.iter().map(|(t, n)| format!("{t} {n}")).collect();
        println!(
            "{kind:<11} {:>6} {:>8} {:>8} {:>14} {:>8} {:>8} {:>6} {:>15} {:>15}  {}",
            k.injections,
            k.detected,
            k.not_detected,
            opt3(k.latency_ticks),
            k.recovered_supervisor,
            k.recovered_after_reset,
            k.not_recovered,
            opt2(k.recovery_s_supervisor),
            opt2(k.recovery_s_reset),
            trips.join(", ")
        );
    }
    if !s.trips_between.is_empty() {
        let b: Vec<String> = s
            .trips_between
            .iter()
            .map(|(c, n)| format!("{c} {n}"))
            .collect();
        println!(
            "\ntrips with no injection active (after the trial of kind): {}",
            b.join(", ")
        );
    }
    println!(
        "\n{} cases in {:.1} s wall on {} threads (seed {})",
        reports.len(),
        started.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
        args.seed
    );
    if let Some(path) = &args.json {
        let doc = serde_json::json!({ "seed": args.seed, "summary": s, "cases": reports });
        let text = serde_json::to_string_pretty(&doc).unwrap_or_default();
        if let Err(e) = std::fs::write(path, text) {
            return fail(EXIT_FAILED, format!("{}: {e}", path.display()));
        }
        println!("wrote {}", path.display());
    }
    if s.panics > 0 || s.unsafe_outputs > 0 {
        ExitCode::from(EXIT_FAILED)
    } else {
        ExitCode::SUCCESS
    }
}
