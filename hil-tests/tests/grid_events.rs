//! Grid events: the Table I converter with the IMC
//! virtual admittance at `P_r = 0.5`, `Q_r = 0.3` pu, on the paper's grid
//! (SCR 18 with `C_g`) and on a weak grid (SCR 2, no `C_g`). One table, one
//! loop. Each row's scenario is a file under `params/scenarios/events/`, so
//! a user can run and plot it:
//!
//! ```sh
//! cargo run --release -p plant-sim -- run params/scenarios/events/scr2-sag-0.5pu-300ms.toml --plot
//! ```
//!
//! Every row must ride through ([`Expect::RideThrough`], the checks in
//! `hil_tests::events`, no pole slip among them), except where physics
//! leaves the controller no choice: then the row asserts that reason with
//! numbers, a clean trip and the firmware's automatic restart within the
//! same run, with `P` and `Q` back ([`Expect::TripAndRestart`]). The report
//! prints, per row, the peak current and the recovery time.
//!
//! Add an event: a scenario file in `params/scenarios/events/` and a row
//! here. See docs/testing.md.

use hil_tests::check::assert_all_passed;
use hil_tests::events::{self, Expect, GridEvent, CRITERIA};

use Expect::{RideThrough, TripAndRestart};

/// The table.
const EVENTS: &[GridEvent] = &[
    // The paper's grid: SCR 18, C_g 1.75 pu (160 Hz anti-resonance).
    GridEvent {
        name: "SCR 18 + C_g: phase jump +20 deg",
        scenario: "events/scr18-phase-jump-plus20.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 18 + C_g: phase jump -20 deg",
        scenario: "events/scr18-phase-jump-minus20.toml",
        expect: RideThrough,
    },
    // The hardest row: the jump rings the L_g-C_g resonance and the PCC
    // voltage rises to 1.69 pu, above what the modulator can make
    // (V_dc/sqrt3 = 1.414 pu) for 5.5 ms. Before the firmware limited the
    // current the loop really tracks (`i_r + (v_ff - v)/k_p`) and held its
    // power loops while limited, this tripped at 2.08 pu 3.5 ms after the
    // jump; it now rides through with a 1.88 pu peak (sampled).
    GridEvent {
        name: "SCR 18 + C_g: phase jump +40 deg",
        scenario: "events/scr18-phase-jump-plus40.toml",
        expect: RideThrough,
    },
    // At +60 deg the ring takes the PCC voltage to 1.9 pu, above the
    // modulator's 1.41 pu: no converter voltage holds the current, and it
    // trips on overcurrent 2.8 ms after the jump. The supervisor restarts
    // it within the run.
    GridEvent {
        name: "SCR 18 + C_g: phase jump +60 deg (trip, automatic restart)",
        scenario: "events/scr18-phase-jump-plus60.toml",
        expect: TripAndRestart,
    },
    GridEvent {
        name: "SCR 18 + C_g: RoCoF +2 Hz/s for 0.5 s",
        scenario: "events/scr18-rocof-plus2-0.5s.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 18 + C_g: RoCoF -2 Hz/s for 0.5 s",
        scenario: "events/scr18-rocof-minus2-0.5s.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 18 + C_g: RoCoF +0.5 Hz/s for 3 s",
        scenario: "events/scr18-rocof-plus0.5-3s.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 18 + C_g: RoCoF -0.5 Hz/s for 3 s",
        scenario: "events/scr18-rocof-minus0.5-3s.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 18 + C_g: sag to 0.5 pu for 300 ms",
        scenario: "events/scr18-sag-0.5pu-300ms.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 18 + C_g: sag to 0.2 pu for 150 ms",
        scenario: "events/scr18-sag-0.2pu-150ms.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 18 + C_g: voltage step +0.05 pu",
        scenario: "events/scr18-voltage-step-plus0.05pu.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 18 + C_g: voltage step -0.05 pu",
        scenario: "events/scr18-voltage-step-minus0.05pu.toml",
        expect: RideThrough,
    },
    // A weak grid: SCR 2, no C_g.
    GridEvent {
        name: "SCR 2: phase jump +20 deg",
        scenario: "events/scr2-phase-jump-plus20.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 2: phase jump -20 deg",
        scenario: "events/scr2-phase-jump-minus20.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 2: phase jump +40 deg",
        scenario: "events/scr2-phase-jump-plus40.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 2: RoCoF +2 Hz/s for 0.5 s",
        scenario: "events/scr2-rocof-plus2-0.5s.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 2: RoCoF -2 Hz/s for 0.5 s",
        scenario: "events/scr2-rocof-minus2-0.5s.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 2: RoCoF +0.5 Hz/s for 3 s",
        scenario: "events/scr2-rocof-plus0.5-3s.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 2: RoCoF -0.5 Hz/s for 3 s",
        scenario: "events/scr2-rocof-minus0.5-3s.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 2: sag to 0.5 pu for 300 ms",
        scenario: "events/scr2-sag-0.5pu-300ms.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 2: sag to 0.2 pu for 150 ms",
        scenario: "events/scr2-sag-0.2pu-150ms.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 2: voltage step +0.05 pu",
        scenario: "events/scr2-voltage-step-plus0.05pu.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR 2: voltage step -0.05 pu",
        scenario: "events/scr2-voltage-step-minus0.05pu.toml",
        expect: RideThrough,
    },
    // Grid strength steps, no C_g.
    GridEvent {
        name: "SCR step 10 -> 2",
        scenario: "events/scr10-to-scr2.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "SCR step 2 -> 10",
        scenario: "events/scr2-to-scr10.toml",
        expect: RideThrough,
    },
    // Table I with an LCL filter (C_f 0.05 pu, L_fg 0.05 pu, R_d 0.031
    // pu; the controller measures the converter-side current and the
    // capacitor-node voltage), no C_g.
    GridEvent {
        name: "LCL, SCR 18: phase jump +20 deg",
        scenario: "events/lcl-scr18-phase-jump-plus20.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "LCL, SCR 2: sag to 0.5 pu for 300 ms",
        scenario: "events/lcl-scr2-sag-0.5pu-300ms.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "LCL: SCR step 10 -> 2",
        scenario: "events/lcl-scr10-to-scr2.toml",
        expect: RideThrough,
    },
    // The damped LCL filter (R_d 0.29 pu) on the SCR-18 grid with its C_g
    // (1.75 pu) at the PCC, behind L_fg.
    GridEvent {
        name: "LCL with C_g, SCR 18: phase jump +20 deg",
        scenario: "events/lcl-cg-scr18-phase-jump-plus20.toml",
        expect: RideThrough,
    },
    GridEvent {
        name: "LCL with C_g: SCR 18 -> SCR 10 without C_g -> back",
        scenario: "events/lcl-cg-scr18-to-scr10-without-cg.toml",
        expect: RideThrough,
    },
];

#[test]
fn grid_events_are_ridden_through() {
    let results: Vec<_> = EVENTS.iter().map(|e| events::run(e, &CRITERIA)).collect();
    assert_all_passed("grid events", &results);
}
