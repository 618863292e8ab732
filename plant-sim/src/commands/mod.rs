//! The CLI's subcommands, one module each: the module parses its arguments
//! (a `clap::Args` struct) and returns the process exit code from its
//! `main`. To add one (`admittance`, `stability`, `reproduce`, ...): a
//! file here, a `pub mod` line below, a variant of `Command` in `main.rs`.
//!
//! Exit codes shared by all: 0 success, 1 the work failed (an I/O error, a
//! failed run), 2 bad input (command line or scenario file).

pub mod admittance;
pub mod faults;
pub mod reproduce;
pub mod ride_through_map;
pub mod run;
pub mod stability;
pub mod sweep;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use plant_sim::error::CaseError;
use plant_sim::figures::FigureError;
use plant_sim::render::PlotError;
use plant_sim::scenario::{Override, OverrideError};
use std::fmt;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

/// clap's parser of `--set KEY=VALUE`.
pub fn parse_set(s: &str) -> Result<Override, OverrideError> {
    Override::parse(s)
}

/// A command-line value refused by one of the parsers here (clap shows it
/// after the option's name).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ArgError {
    /// What was given.
    pub given: String,
    /// What is expected instead.
    pub expected: &'static str,
}

impl fmt::Display for ArgError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`: {}", self.given, self.expected)
    }
}

impl std::error::Error for ArgError {}

/// Why one piece of a command's work failed: a figure, a case, a file.
#[derive(Debug)]
pub enum WorkError {
    /// A figure (by its paper label) could not be computed.
    Figure {
        /// The figure's ID (`y_ap1`).
        id: String,
        /// Why.
        source: FigureError,
    },
    /// A figure could not be drawn.
    Draw {
        /// The figure's ID or file name.
        id: String,
        /// Why (naming the image file).
        source: PlotError,
    },
    /// A case of a campaign could not be run.
    Case {
        /// The case's name.
        case: String,
        /// Why.
        source: CaseError,
    },
    /// A file could not be written.
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

impl fmt::Display for WorkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Figure { id, source } => write!(f, "Fig. {id}: {source}"),
            Self::Draw { id, source } => write!(f, "Fig. {id}: {source}"),
            Self::Case { case, source } => write!(f, "{case}: {source}"),
            Self::Write { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl std::error::Error for WorkError {}

/// Bad input: the command line or a scenario file.
pub const EXIT_BAD_INPUT: u8 = 2;
/// The work itself failed.
pub const EXIT_FAILED: u8 = 1;

/// Creates the output directory `dir`; the exit code on failure.
pub fn create_out_dir(dir: &std::path::Path) -> Result<(), ExitCode> {
    std::fs::create_dir_all(dir).map_err(|e| {
        fail(
            EXIT_FAILED,
            format!("{}: cannot create the output directory: {e}", dir.display()),
        )
    })
}

/// Prints `msg` on stderr and returns `code`.
pub fn fail(code: u8, msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(code)
}

/// The cases that succeeded, in order, and whether any failed; each failure
/// is printed on stderr as it is met.
pub fn report_failures<T, E: fmt::Display>(results: Vec<Result<T, E>>) -> (Vec<T>, bool) {
    let mut done = Vec::new();
    let mut failed = false;
    for r in results {
        match r {
            Ok(d) => done.push(d),
            Err(e) => {
                eprintln!("error: {e}");
                failed = true;
            }
        }
    }
    (done, failed)
}

/// A progress bar of `len` steps with `template` (indicatif's), drawn on
/// stderr when it is a terminal, hidden otherwise.
pub fn progress_bar(len: u64, template: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::hidden());
    if std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::stderr());
    }
    bar.set_style(
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}
