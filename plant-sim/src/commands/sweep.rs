//! `plant-sim sweep`: a parameter study over a base scenario, and `plant-sim
//! merge`, which joins the outputs of its shards.

use super::{fail, EXIT_BAD_INPUT, EXIT_FAILED};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use plant_sim::columnar::{merge_parquet, write_table};
use plant_sim::render::draw_map;
use plant_sim::sweep::map::stability_map;
use plant_sim::sweep::Table;
use plant_sim::sweep::{merge_csv, run_cases, Shard, Spec};
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// The options of `plant-sim sweep`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = "\
Example (the paper's 25-value f_ff sweep, 1 to 2000 Hz log-spaced, both designs):

  cargo run --release -p plant-sim -- sweep params/sweeps/ff-25.toml --out out

A 4-way split (e.g. a Slurm job array, docs/cluster.md), then the merge:

  plant-sim sweep SPEC.toml --shard 1/4 --out parts   (... 2/4, 3/4, 4/4)
  plant-sim merge --spec SPEC.toml --out out/NAME.csv parts/NAME.shard-*-of-4.csv

Exit status: 0 done (whatever the verdicts; a case that fails has its error in the
`error` column), 1 writing failed, 2 bad command line or spec.")]
pub struct SweepArgs {
    /// Sweep spec (TOML): `base` scenario, `[[axes]]` with `key` and `values`,
    /// `linear` or `log` = { from, to, n }; see docs/sweeps.md.
    #[arg(value_name = "SPEC.toml")]
    pub spec: PathBuf,

    /// Directory for NAME.csv, NAME.parquet (the same table) and, for a two-axis sweep (or with [map] in the
    /// spec), the stability map NAME-map.png/.svg.
    #[arg(long, value_name = "DIR", default_value = "out")]
    pub out: PathBuf,

    /// Run only shard K of N (cases whose number is K-1 modulo N), written
    /// as NAME.shard-K-of-N.csv; join them with `plant-sim merge`.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,

    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,

    /// Print one JSON line on stdout: {"cases", "wall_s", "outputs"}.
    #[arg(long)]
    pub json: bool,
}

/// Runs `sweep`; returns the exit code.
pub fn main(args: &SweepArgs) -> ExitCode {
    let spec = match Spec::load(&args.spec) {
        Ok(s) => s,
        Err(e) => return fail(EXIT_BAD_INPUT, e),
    };
    if let Err(code) = super::create_out_dir(&args.out) {
        return code;
    }
    if let Some(n) = args.jobs {
        // Only fails if the global pool was built already: it keeps its size.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build_global();
    }
    let cases = spec.cases(args.shard);
    let bar = ProgressBar::with_draw_target(
        Some(cases.len() as u64),
        if std::io::stderr().is_terminal() {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    bar.set_style(
        ProgressStyle::with_template(
            "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} cases ({per_sec}, ETA {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(spec.name.clone());
    let started = Instant::now();
    let table = run_cases(&spec, &cases, || bar.inc(1));
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();

    let stem = match args.shard {
        Some(s) => format!("{}.shard-{}-of-{}", spec.name, s.k, s.n),
        None => spec.name.clone(),
    };
    let csv = args.out.join(format!("{stem}.csv"));
    let written = std::fs::File::create(&csv).and_then(|f| {
        let mut w = BufWriter::new(f);
        table.write_csv(&mut w)?;
        w.flush()
    });
    if let Err(e) = written {
        return fail(EXIT_FAILED, format!("{}: {e}", csv.display()));
    }
    let parquet = args.out.join(format!("{stem}.parquet"));
    if let Err(e) = write_table(&table, &parquet) {
        return fail(EXIT_FAILED, format!("{}: {e}", parquet.display()));
    }
    let mut outputs = vec![csv, parquet];
    if args.shard.is_none() {
        match draw_stability_map(&spec, &table, &args.out) {
            Ok(maps) => outputs.extend(maps),
            Err(code) => return code,
        }
    }
    let unstable = table.column("eigen_stable").map_or(0, |c| {
        table
            .rows
            .iter()
            .filter(|r| r[c] == plant_sim::sweep::Cell::Bool(false))
            .count()
    });
    let failed = table.column("error").map_or(0, |c| {
        table
            .rows
            .iter()
            .filter(|r| r[c] != plant_sim::sweep::Cell::Null)
            .count()
    });
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "spec": spec.name,
                "cases": cases.len(),
                "unstable": unstable,
                "failed": failed,
                "wall_s": wall,
                "outputs": outputs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            })
        );
    } else {
        println!(
            "{}: {} cases in {wall:.2} s ({} unstable by eigenvalues, {} failed)",
            spec.name,
            cases.len(),
            unstable,
            failed
        );
        for p in &outputs {
            println!("  wrote {}", p.display());
        }
    }
    ExitCode::SUCCESS
}

/// The stability map of a two-axis sweep (or one with `[map]`), as
/// `DIR/NAME-map.png` and `.svg`; nothing for other sweeps.
fn draw_stability_map(spec: &Spec, table: &Table, dir: &Path) -> Result<Vec<PathBuf>, ExitCode> {
    let Some(map) = spec
        .map
        .as_ref()
        .and_then(|m| stability_map(spec, m, table))
    else {
        return Ok(Vec::new());
    };
    let mut written = Vec::new();
    for ext in ["png", "svg"] {
        let path = dir.join(format!("{}-map.{ext}", spec.name));
        if let Err(e) = draw_map(&map, &path) {
            return Err(fail(EXIT_FAILED, format!("{}: {e}", path.display())));
        }
        written.push(path);
    }
    Ok(written)
}

/// The options of `plant-sim merge`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = "\
Example:

  plant-sim merge --spec params/sweeps/ff-scr-map.toml --out out/ff-scr-map.csv \\
      parts/ff-scr-map.shard-*-of-8.csv

The result is byte for byte the CSV the unsharded sweep writes (and the
same table in Parquet, when the shards' .parquet files are beside them). With
--spec, a two-axis sweep's stability map (NAME-map.png/.svg) is drawn beside
the merged CSV, the same map the unsharded sweep draws. Exit status: 0
done, 1 writing failed, 2 the shards do not make one sweep (different columns,
a case twice or missing).")]
pub struct MergeArgs {
    /// The shards' CSV files (`sweep --shard K/N` outputs), in any order.
    #[arg(value_name = "SHARD.csv", required = true)]
    pub shards: Vec<PathBuf>,

    /// The merged CSV; when every shard has its .parquet beside its .csv,
    /// the merged Parquet is written beside it too.
    #[arg(long, value_name = "FILE.csv")]
    pub out: PathBuf,

    /// The sweep spec: check that every one of its cases is there (without
    /// it, only that none is missing below the largest), and draw its
    /// stability map (two-axis sweeps, or [map] in the spec) beside --out.
    #[arg(long, value_name = "SPEC.toml")]
    pub spec: Option<PathBuf>,
}

/// Runs `merge`; returns the exit code.
pub fn merge(args: &MergeArgs) -> ExitCode {
    let spec = match args.spec.as_deref().map(Spec::load).transpose() {
        Ok(s) => s,
        Err(e) => return fail(EXIT_BAD_INPUT, e),
    };
    let expected = spec.as_ref().map(Spec::len);
    let mut texts = Vec::new();
    for p in &args.shards {
        match std::fs::read_to_string(p) {
            Ok(t) => texts.push((p.display().to_string(), t)),
            Err(e) => return fail(EXIT_BAD_INPUT, format!("{}: {e}", p.display())),
        }
    }
    let merged = match merge_csv(&texts, expected) {
        Ok(m) => m,
        Err(e) => return fail(EXIT_BAD_INPUT, e),
    };
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Err(e) = std::fs::create_dir_all(dir) {
            return fail(EXIT_FAILED, format!("{}: {e}", dir.display()));
        }
    }
    if let Err(e) = std::fs::write(&args.out, &merged) {
        return fail(EXIT_FAILED, format!("{}: {e}", args.out.display()));
    }
    println!("wrote {}", args.out.display());
    if let Some(spec) = &spec {
        let table = match Table::from_csv(&merged, spec.columns()) {
            Ok(t) => t,
            Err(e) => return fail(EXIT_BAD_INPUT, format!("{}: {e}", args.out.display())),
        };
        let dir = args.out.parent().unwrap_or(Path::new(""));
        match draw_stability_map(spec, &table, dir) {
            Ok(maps) => maps.iter().for_each(|p| println!("wrote {}", p.display())),
            Err(code) => return code,
        }
    }
    let parquets: Vec<PathBuf> = args
        .shards
        .iter()
        .map(|p| p.with_extension("parquet"))
        .collect();
    if parquets.iter().all(|p| p.is_file()) {
        let out = args.out.with_extension("parquet");
        if let Err(e) = merge_parquet(&parquets, &out) {
            return fail(EXIT_FAILED, format!("{}: {e}", out.display()));
        }
        println!("wrote {}", out.display());
    }
    ExitCode::SUCCESS
}
