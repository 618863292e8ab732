//! `plant-sim run`: one scenario in the time domain.

use super::{fail, EXIT_BAD_INPUT, EXIT_FAILED};
use gfm_firmware::Real;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use plant_sim::columnar::ParquetWriter;
use plant_sim::engine::overview::{dq_of, Overview, PlotRecord};
use plant_sim::engine::summary::{Summary, SummaryBuilder};
use plant_sim::engine::{Engine, EngineError};
use plant_sim::output::{summary_json, summary_text, Background, SampleSink};
use plant_sim::render::{draw_dq, full_figure, zoom_figure, PlotError};
use plant_sim::scenario::{Override, Scenario};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The options of `plant-sim run` (its description is on `Command::Run` in
/// `main.rs`, where clap reads it).
#[derive(Debug, clap::Args)]
#[command(after_long_help = "\
Example (the paper's Fig. destab_ap1: conventional virtual admittance, f_ff stepped
from 50 Hz to 1500 Hz at 4 s on the SCR-18 grid with its 160 Hz anti-resonance):

  cargo run --release -p plant-sim -- run params/scenarios/sim-conv-ff-step.toml --json --plot

Exit status: 0 done, 1 the run or writing its files failed, 2 bad command line or
scenario file (the message names the file, the field and the reason).")]
pub struct RunArgs {
    /// Scenario file (TOML), e.g. params/scenarios/sim-conv-ff-step.toml. Paths
    /// inside it (the converter and grid files) are relative to it.
    #[arg(value_name = "SCENARIO.toml")]
    pub scenario: PathBuf,

    /// Override a scenario field, by the key path the errors use (repeatable):
    /// --set grid.scr=10 --set converter.f_ff_hz=1500 --set events[1].t_s=3.5.
    /// A quantity may be given in the other unit (grid.c_g_pu over a file
    /// that sets c_g_f). Validated exactly as the file is.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = super::parse_set)]
    pub set: Vec<Override>,

    /// Directory for the output files (created if missing): NAME.csv and, with
    /// --plot, NAME-dq.png/.svg and NAME-dq-zoom.png/.svg.
    #[arg(long, value_name = "DIR", default_value = "out")]
    pub out: PathBuf,

    /// Simulated time in seconds, replacing the scenario's run.duration_s.
    /// Every event must still fall inside the run.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,

    /// Format of the time series: csv (NAME.csv) or parquet (NAME.parquet,
    /// the same columns; numbers as DOUBLE, status as a string).
    #[arg(long, value_enum, default_value = "csv")]
    pub format: Format,

    /// Print exactly one JSON object on stdout instead of the text summary:
    /// {"scenario", "ticks", "segments": [{"t_start_s", "t_end_s", "stable",
    /// "dominant_hz", "growth_per_s", ...}], "final": {"p_pu", "q_pu", ...}, ...}.
    /// dominant_hz is the oscillation frequency seen in the dq frame (a grid
    /// resonance f_res appears at f_res -/+ 50 Hz); growth_per_s is its
    /// exponential growth rate (negative: it decays); stable is growth_per_s < 0
    /// (see docs/scenarios.md for the floor, limit-cycle and trip rules).
    #[arg(long)]
    pub json: bool,

    /// Keep every N-th control period in the CSV (1 = all: 4 kHz for Table I,
    /// 50 kHz for Table II). The stability analysis always uses every period.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub decimate: u64,

    /// Run the controller in double precision (f64) instead of the f32 the
    /// Cortex-M4F runs. The plant is always f64.
    #[arg(long = "f64")]
    pub double: bool,

    /// Refuse a run whose CSV would be larger than this many GiB (the
    /// estimate is printed; use --decimate to keep fewer periods).
    #[arg(long, value_name = "GIB", default_value_t = 50.0)]
    pub max_output_gib: f64,

    /// Also draw the dq currents and PCC voltages (two stacked panels, pu,
    /// events marked) over the whole run and zoomed on the first unstable
    /// interval, as PNG and SVG.
    #[arg(long)]
    pub plot: bool,
}

/// Opens the time series' file, written on threads of its own.
type OpenSink = fn(&Path) -> std::io::Result<Background>;

/// The time series' file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Comma-separated text with a header row.
    Csv,
    /// Apache Parquet (pandas, polars, R read it natively).
    Parquet,
}

/// Runs the subcommand; returns the exit code.
pub fn main(args: &RunArgs) -> ExitCode {
    let started = Instant::now();
    let scenario = match Scenario::load_with(&args.scenario, &args.set) {
        Ok(s) => s,
        Err(e) => return fail(EXIT_BAD_INPUT, e),
    };
    let scenario = match args.duration {
        Some(d) => match scenario.with_duration(d) {
            Ok(s) => s,
            Err(e) => return fail(EXIT_BAD_INPUT, e),
        },
        None => scenario,
    };
    if let Err(e) = check_resources(&scenario, args) {
        return fail(EXIT_BAD_INPUT, e);
    }
    if let Err(code) = super::create_out_dir(&args.out) {
        return code;
    }

    let (ext, open): (_, OpenSink) = match args.format {
        Format::Csv => ("csv", Background::csv),
        Format::Parquet => ("parquet", |p| {
            Background::spawn(Box::new(ParquetWriter::create(p)?))
        }),
    };
    let csv = args.out.join(format!("{}.{ext}", scenario.name));
    let sink = match open(&csv) {
        Ok(w) => Box::new(w),
        Err(e) => return fail(EXIT_FAILED, format!("{}: {e}", csv.display())),
    };
    let run = if args.double {
        simulate::<f64>(&scenario, args, sink, "f64")
    } else {
        simulate::<f32>(&scenario, args, sink, "f32")
    };
    let (summary, record) = match run {
        Ok(r) => r,
        Err(RunError::Engine(e)) => {
            return fail(EXIT_FAILED, format!("{}: {e}", scenario.file.display()))
        }
        Err(RunError::Write(e)) => return fail(EXIT_FAILED, format!("{}: {e}", csv.display())),
        Err(e @ RunError::TooLarge { .. }) => return fail(EXIT_BAD_INPUT, e),
    };
    let mut figures = Vec::new();
    if let Some(record) = &record {
        match plot(&scenario, record, &summary, &args.out) {
            Ok(f) => figures = f,
            Err(e) => return fail(EXIT_FAILED, e),
        }
    }

    // Everything the command did: loading, the run, the segment analysis,
    // the time series' file and the figures.
    let wall = started.elapsed();
    if args.json {
        let mut v = serde_json::to_value(&summary).unwrap_or_default();
        if let Some(obj) = v.as_object_mut() {
            obj.insert(
                "outputs".into(),
                serde_json::json!({
                    "csv": csv.display().to_string(),
                    "figures": figures.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
                }),
            );
            obj.insert("wall_s".into(), serde_json::json!(wall.as_secs_f64()));
            println!("{v}");
        } else {
            println!("{}", summary_json(&summary));
        }
    } else {
        print!("{}", summary_text(&summary));
        println!("  wrote {}", csv.display());
        for f in &figures {
            println!("  wrote {}", f.display());
        }
        println!(
            "  {:.2} s wall for the whole command (load, run, segment analysis, files, figures): \
             {:.2} million control periods per second",
            wall.as_secs_f64(),
            summary.ticks as f64 / wall.as_secs_f64().max(1e-9) / 1e6
        );
    }
    ExitCode::SUCCESS
}

/// Bytes per CSV row, a generous estimate (24 numbers of up to 20
/// characters, the status, the separators).
const CSV_ROW_BYTES: u64 = 24 * 21 + 30;

const GIB: f64 = (1u64 << 30) as f64;

/// Refuses, before anything is written, a run whose CSV would be above
/// `--max-output-gib`. The run itself streams: it holds only the summary's
/// bounded accumulators and, with `--plot`, the bounded [`PlotRecord`],
/// whatever its length.
fn check_resources(scenario: &Scenario, args: &RunArgs) -> Result<(), RunError> {
    let ticks = scenario.ticks();
    let rows = ticks / args.decimate + 1;
    let csv_gib = rows as f64 * CSV_ROW_BYTES as f64 / GIB;
    if csv_gib.is_nan() || csv_gib > args.max_output_gib || args.max_output_gib.is_nan() {
        return Err(RunError::TooLarge {
            file: scenario.file.clone(),
            duration_s: scenario.duration_s,
            ticks,
            rows,
            csv_gib,
            max_output_gib: args.max_output_gib,
        });
    }
    Ok(())
}

/// Why a run was refused or stopped.
#[derive(Debug)]
enum RunError {
    /// Its CSV would be above `--max-output-gib`.
    TooLarge {
        file: PathBuf,
        duration_s: f64,
        ticks: u64,
        rows: u64,
        csv_gib: f64,
        max_output_gib: f64,
    },
    /// The engine stopped.
    Engine(EngineError),
    /// The time series could not be written.
    Write(std::io::Error),
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooLarge {
                file,
                duration_s,
                ticks,
                rows,
                csv_gib,
                max_output_gib,
            } => write!(
                f,
                "{}: run.duration_s = {duration_s} s is {ticks} control periods: the CSV would be \
                 about {csv_gib:.3e} GiB ({rows} rows), above --max-output-gib {max_output_gib}; \
                 keep fewer rows with --decimate N, or shorten the run",
                file.display()
            ),
            Self::Engine(e) => write!(f, "{e}"),
            Self::Write(e) => write!(f, "{e}"),
        }
    }
}

/// The run, streamed: every period goes to the summary accumulator (which
/// analyses each segment on a thread of its own when it ends), every
/// `decimate`-th to `sink` (which writes on a thread of its own) as it is
/// computed, and (with `--plot` only) to the bounded record of the figures. A progress bar shows on stderr once it
/// has taken a second (only when stderr is a terminal).
fn simulate<T: Real>(
    scenario: &Scenario,
    args: &RunArgs,
    mut sink: Box<dyn SampleSink>,
    float: &str,
) -> Result<(Summary, Option<PlotRecord>), RunError> {
    let mut engine = Engine::<T>::new(scenario).map_err(RunError::Engine)?;
    let total = engine.ticks_total();
    let mut summary = SummaryBuilder::new(scenario, float).analyse_in_background();
    if args.plot {
        summary = summary.keep_first_unstable();
    }
    let mut overview = args.plot.then(|| Overview::new(scenario.ts_s()));
    let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template(
            "{msg} [{elapsed_precise}] {wide_bar} {percent:>3}% ({human_pos}/{human_len} periods, ETA {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(scenario.name.clone());
    let tty = std::io::stderr().is_terminal();
    let started = Instant::now();
    let mut shown = false;
    let chunk = (total / 200).clamp(1000, 100_000);
    let decimate = args.decimate;
    while !engine.is_done() {
        let end = (engine.ticks_done() + chunk).min(total);
        while engine.ticks_done() < end {
            let k = engine.ticks_done();
            engine.step().map_err(RunError::Engine)?;
            let s = engine.sample();
            summary.push(&s);
            if k % decimate == 0 {
                sink.write(&s).map_err(RunError::Write)?;
            }
            if let Some(o) = &mut overview {
                o.push(dq_of(&s));
            }
        }
        if !shown && tty && started.elapsed() > Duration::from_secs(1) {
            bar.set_draw_target(ProgressDrawTarget::stderr());
            shown = true;
        }
        bar.set_position(engine.ticks_done());
    }
    bar.finish_and_clear();
    sink.finish().map_err(RunError::Write)?;
    let (summary, zoom) = summary.finish_with_record();
    Ok((
        summary,
        overview.map(|overview| PlotRecord { overview, zoom }),
    ))
}

/// The whole run from the overview, and the zoom on the first unstable
/// segment from every period of its analysed window (the zoom is clipped
/// to that window).
fn plot(
    scenario: &Scenario,
    record: &PlotRecord,
    summary: &Summary,
    out: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    let mut written = Vec::new();
    let mut figures = vec![("dq", full_figure(scenario, record))];
    if let (Some(mut z), Some((a, b))) = (zoom_figure(scenario, summary), record.zoom_span_s()) {
        z.t_range_s = (z.t_range_s.0.max(a), z.t_range_s.1.min(b));
        figures.push(("dq-zoom", z));
    }
    for (suffix, fig) in figures {
        for ext in ["png", "svg"] {
            let path = out.join(format!("{}-{suffix}.{ext}", scenario.name));
            draw_dq(&path, record, &fig).map_err(|e| e.at(&path))?;
            written.push(path);
        }
    }
    Ok(written)
}
