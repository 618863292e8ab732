//! `plant-sim reproduce`: every figure of the paper's Sections III–V that
//! the simulator can make, as PNG, SVG and CSV, and `index.md`.

use super::{fail, progress_bar, report_failures, WorkError, EXIT_BAD_INPUT, EXIT_FAILED};
use plant_sim::figures::index::{index_md, Made};
use plant_sim::figures::{self, Figure, Inputs, Size, ALL};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Regenerate the paper's figures (Sections III–V): admittance Bode plots
/// (analytic lines, simulation dots), the f_ff sweeps, lambda_min with the
/// grid anti-resonance marked, the time-domain instability and stable runs,
/// the laboratory-parameter admittances, Y_c vs Y_g, and the Nyquist plots
/// of L_m.
///
/// Writes, in DIR, for each figure ID (the paper's label, e.g. y_ap1):
/// ID.png, ID.svg and ID.csv (the data drawn), and index.md: every figure
/// next to the paper's claims it checks and the number from this
/// reproduction that checks each. Scenarios are read from
/// PARAMS/scenarios/ (converter, grid, operating point, delay), the
/// simulation dots are the admittance of the z-domain linearisation of
/// the firmware's closed loop. Figures are computed in parallel.
#[derive(Debug, clap::Args)]
#[command(after_long_help = "\
Example:

  cargo run --release -p plant-sim -- reproduce --out out/figures

Exit status: 0 every figure written (index.md says which of the paper's claims the
numbers support), 1 a figure could not be computed or written, 2 bad command line or
parameter files.")]
pub struct ReproduceArgs {
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR", default_value = "out/figures")]
    pub out: PathBuf,

    /// The parameter directory holding scenarios/, converters/ and grids/.
    /// Like every path on the command line, relative to the working
    /// directory; the paths inside its files are relative to those files.
    /// Default: ./params when the working directory has one (the
    /// repository's root), else the params/ of the repository this binary
    /// was built from.
    #[arg(long, value_name = "DIR")]
    pub params: Option<PathBuf>,

    /// A reduced, faster set (coarser curves, 7 f_ff values per sweep):
    /// the same figures and checks, for previews and tests.
    #[arg(long)]
    pub quick: bool,

    /// Only these figures (comma-separated IDs, e.g. y_ap1,lamda_ap12).
    #[arg(long, value_name = "IDS", value_delimiter = ',')]
    pub only: Vec<String>,

    /// Log-spaced frequencies per analytic curve (default 400; 90 with --quick).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(8..=100_000))]
    pub points: Option<u64>,

    /// Simulation dots per curve (default 36; 10 with --quick).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(2..=1000))]
    pub dots: Option<u64>,

    /// f_ff values of the sweeps, log-spaced 1–2000 Hz (default 25, the
    /// paper's; 7 with --quick).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(3..=200))]
    pub sweep: Option<u64>,
}

/// One figure, computed and written.
struct Done {
    figure: Figure,
    files: Vec<String>,
    wall_s: f64,
}

fn make(id: &str, f: figures::FigureFn, inputs: &Inputs, out: &Path) -> Result<Done, WorkError> {
    let started = Instant::now();
    let figure = f(inputs).map_err(|source| WorkError::Figure {
        id: id.to_owned(),
        source,
    })?;
    let csv = out.join(format!("{id}.csv"));
    figures::csv::write_file(&csv, &figure).map_err(|source| WorkError::Write {
        path: csv.clone(),
        source,
    })?;
    let drawn = plant_sim::render::draw(&figure, out).map_err(|source| WorkError::Draw {
        id: id.to_owned(),
        source,
    })?;
    let name = |p: &Path| {
        p.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    };
    let mut files: Vec<String> = drawn.iter().map(|p| name(p)).collect();
    files.push(name(&csv));
    Ok(Done {
        figure,
        files,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// The parameter directory: `given` (relative to the working directory),
/// else `./params` if it holds `scenarios/`, else the repository's
/// `params/` next to this crate.
fn params_dir(given: Option<&Path>) -> PathBuf {
    if let Some(p) = given {
        return p.to_path_buf();
    }
    let here = PathBuf::from("params");
    if here.join("scenarios").is_dir() {
        return here;
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../params")
}

/// Runs the subcommand; returns the exit code.
pub fn main(args: &ReproduceArgs) -> ExitCode {
    let started = Instant::now();
    let base = if args.quick { Size::QUICK } else { Size::FULL };
    let size = Size {
        points: args.points.map_or(base.points, |n| n as usize),
        dots: args.dots.map_or(base.dots, |n| n as usize),
        sweep_values: args.sweep.map_or(base.sweep_values, |n| n as usize),
    };
    let params = params_dir(args.params.as_deref());
    if !params.join("scenarios").is_dir() {
        return fail(
            EXIT_BAD_INPUT,
            format!(
                "{}: not a parameter directory (no scenarios/ in it); pass --params",
                params.display()
            ),
        );
    }
    let unknown: Vec<&String> = args
        .only
        .iter()
        .filter(|id| !ALL.iter().any(|(a, _)| a == id))
        .collect();
    if !unknown.is_empty() {
        return fail(
            EXIT_BAD_INPUT,
            format!(
                "unknown figure(s) {unknown:?}; known: {}",
                ALL.iter().map(|(a, _)| *a).collect::<Vec<_>>().join(", ")
            ),
        );
    }
    if let Err(code) = super::create_out_dir(&args.out) {
        return code;
    }
    let inputs = Inputs {
        params_dir: params,
        size,
    };
    let chosen: Vec<(&str, figures::FigureFn)> = ALL
        .iter()
        .filter(|(id, _)| args.only.is_empty() || args.only.iter().any(|o| o == id))
        .copied()
        .collect();

    let bar = progress_bar(
        chosen.len() as u64,
        "reproduce [{elapsed_precise}] {wide_bar} {pos}/{len} {msg}",
    );
    let results: Vec<Result<Done, WorkError>> = chosen
        .par_iter()
        .map(|(id, f)| {
            let r = make(id, *f, &inputs, &args.out);
            bar.inc(1);
            bar.set_message(id.to_string());
            r
        })
        .collect();
    bar.finish_and_clear();

    let (done, failed) = report_failures(results);
    let wall_s = started.elapsed().as_secs_f64();
    let made: Vec<Made<'_>> = done
        .iter()
        .map(|d| Made {
            figure: &d.figure,
            files: d.files.clone(),
            wall_s: d.wall_s,
        })
        .collect();
    let index = args.out.join("index.md");
    if let Err(e) = std::fs::write(
        &index,
        index_md(&made, wall_s, rayon::current_num_threads(), &size),
    ) {
        return fail(EXIT_FAILED, format!("{}: {e}", index.display()));
    }

    let (mut n, mut ok) = (0, 0);
    for d in &done {
        let holds = d.figure.checks.iter().filter(|c| c.holds).count();
        n += d.figure.checks.len();
        ok += holds;
        println!(
            "  Fig. {:<12} {}/{} checks hold  {:>6.2} s  {}",
            d.figure.id,
            holds,
            d.figure.checks.len(),
            d.wall_s,
            d.files.join(" ")
        );
        for c in d.figure.checks.iter().filter(|c| !c.holds) {
            println!("      does not hold: {} ({})", c.key, c.evidence);
        }
    }
    println!(
        "  {ok} of {n} checks support the paper's claims; wrote {} ({:.1} s wall)",
        index.display(),
        wall_s
    );
    if failed {
        ExitCode::from(EXIT_FAILED)
    } else {
        ExitCode::SUCCESS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_params_default_is_found_outside_the_repository_root() {
        // Tests run in plant-sim/, which has no params/ of its own.
        assert!(params_dir(None).join("scenarios").is_dir());
        let given = Path::new("somewhere/params");
        assert_eq!(params_dir(Some(given)), given);
    }
}
