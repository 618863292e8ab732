//! `plant-sim`: closed-loop simulations of the `gfm-firmware` controller on
//! an averaged converter-and-grid model, driven by TOML scenarios.
//!
//! One subcommand per file in `commands/`; see `plant-sim --help`.

mod commands;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Closed-loop simulator for the grid-forming controller of the IMC
/// virtual-admittance paper: the firmware's own control code (f32, as on the
/// MCU) against a switching-period-averaged converter, L or LCL filter, PCC
/// capacitor and Thevenin grid, integrated exactly between control periods.
#[derive(Debug, Parser)]
#[command(name = "plant-sim", version, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The subcommands. A new one is a variant here and a file in `commands/`.
#[derive(Debug, Subcommand)]
enum Command {
    /// Run a scenario in the time domain; write the time series (CSV),
    /// optionally figures, and print a stability summary.
    ///
    /// The firmware's controller runs against the averaged plant one control
    /// period at a time: sampled at t_k, its duties applied over the next
    /// period (tau_d = 1.5 T_s, the paper's 375 us at 4 kHz; 0.5 T_s with
    /// `[run] computation_delay_periods = 0`).
    ///
    /// The scenario file (TOML, see docs/scenarios.md) names a converter
    /// parameter set (a TOML file: params/converters/ holds the paper's
    /// Table I and Table II; any other set is checked the same way), the
    /// filter (`[network]`: the L filter, or an LCL filter), a grid (L_g, R_g
    /// or a short-circuit ratio, and the PCC capacitor C_g), the operating point
    /// (P_r, Q_r) and timed events: a step of the voltage-feedforward cut-off
    /// f_ff, of P_r or Q_r, of the grid voltage, phase, frequency or RoCoF, of
    /// the grid impedance.
    ///
    /// Writes DIR/NAME.csv: one row per kept control period with the dq
    /// currents and voltages the controller measures (the PCC voltage; with
    /// an LCL filter, the filter capacitor's), in the controller frame (per unit of the
    /// converter's peak phase bases), the references, the abc phase currents
    /// (A) and voltages (V), P and Q (pu), the controller angle and frequency,
    /// the back-EMF, f_ff and the controller status. Prints a summary: for
    /// each interval between events, the dominant oscillation of the dq
    /// signals (its frequency in the dq frame and its exponential growth rate,
    /// estimated from the simulated signal by a matrix-pencil fit) and
    /// whether it decays.
    Run(commands::run::RunArgs),
    /// Compute the converter's dq admittance Y (analytic, linearised or
    /// measured) of a scenario and write it as CSV (per unit, with lambda_min).
    Admittance(commands::admittance::AdmittanceArgs),
    /// Small-signal stability of a scenario: eigenvalues of the linearised
    /// loop and the generalized Nyquist criterion (eq. Lm).
    Stability(commands::stability::StabilityArgs),
    /// Sweep a base scenario over axes of any key path (lists, linear or log
    /// ranges; product or zip), in parallel: per case the eigenvalue verdict
    /// and max |z|, the dominant mode, the Nyquist verdict and distance, the
    /// minimum of lambda_min over a band, optionally the time-domain verdict;
    /// a CSV table and, for two axes, a stability map.
    Sweep(commands::sweep::SweepArgs),
    /// Join the CSV outputs of `sweep --shard K/N` into the table the
    /// unsharded sweep writes.
    Merge(commands::sweep::MergeArgs),
    /// Regenerate the paper's figures (Sections III–V) as PNG, SVG and CSV,
    /// with an index.md of the claims they check.
    Reproduce(commands::reproduce::ReproduceArgs),
    /// Map the large-signal ride-through: operating point against event
    /// severity (phase jumps, sags, unbalanced faults, frequency events),
    /// per VA design and grid, as figures and CSV.
    RideThroughMap(commands::ride_through_map::RideThroughMapArgs),
    /// Closed-loop sensor-fault injection (spikes, stuck channels, dropouts,
    /// gain and offset errors, bit flips, NaN/inf) on the measurements the firmware
    /// sees: ticks per status, detection latency, recovery, safety counts.
    Faults(commands::faults::FaultsArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run(args) => commands::run::main(&args),
        Command::Admittance(args) => commands::admittance::main(&args),
        Command::Stability(args) => commands::stability::main(&args),
        Command::Reproduce(args) => commands::reproduce::main(&args),
        Command::RideThroughMap(args) => commands::ride_through_map::main(&args),
        Command::Faults(args) => commands::faults::main(&args),
        Command::Sweep(args) => commands::sweep::main(&args),
        Command::Merge(args) => commands::sweep::merge(&args),
    }
}
