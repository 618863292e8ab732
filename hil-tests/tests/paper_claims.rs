//! The paper's claims: one table, one loop per cost
//! class. Each row names the claim, where the paper makes it, what is
//! asserted and the number it checks against; its inputs are scenario files
//! under `params/scenarios/`. The report prints every measured number next
//! to its bound; a failure names the claim and by how much it missed.
//!
//! Add a claim: add a row to `CLAIMS` (and, for a new situation, a
//! scenario file). See docs/testing.md.

use hil_tests::check::assert_all_passed;
use hil_tests::claims::{
    Agreement, At, Bumpless, Claim, FfSet, ImcTarget, NyquistClaim, Passivity, Runner, Sign, Test,
    TimeDomain, Verdict, VerdictsAgree,
};

use Verdict::{Stable, Unstable};

const fn agreement(
    name: &'static str,
    scenario: &'static str,
    f_ff_hz: f64,
    f_max_hz: f64,
) -> Claim {
    Claim {
        name,
        paper: "Figs. y_ap1, y_ap2",
        asserts: "injection-measured Y of the f32 simulation (no C_g) = z-domain linearisation to 1e-3, \
                  and = analytic Y_outer within its half-sample timing sensitivity + 1e-3, 100 Hz-f_s/10",
        test: Test::Agreement(Agreement {
            scenario,
            f_ff_hz,
            f_min_hz: 100.0,
            f_max_hz,
            n: 10,
            max_rel_vs_linearised: 1e-3,
        }),
    }
}

const fn verdicts_agree(scenario: &'static str) -> Claim {
    Claim {
        name: "verdicts agree: eigenvalues, Nyquist, time domain",
        paper: "beyond the paper",
        asserts: "per analysed segment: time domain stable iff Nyquist Z = 0 iff no eigenvalue |z| >= 1 (f64 and f32 controller)",
        test: Test::VerdictsAgree(VerdictsAgree { scenario }),
    }
}

/// The table.
const CLAIMS: &[Claim] = &[
        // --- Table I, time domain -------------------------------------------------
        Claim {
            name: "conventional VA, Table I, f_ff 50 -> 1500 Hz at 4 s",
            paper: "Fig. destab_ap1",
            asserts: "stable before the step; after it the oscillation grows, dominant at 100-125 Hz in dq (f_gres - 50 Hz)",
            test: Test::TimeDomain(TimeDomain {
                scenario: "sim-conv-ff-step.toml",
                segments: &[Stable, Stable, Verdict::Grows { dominant_hz: (100.0, 125.0) }],
                final_pq_within: None,
                bumpless: None,
            }),
        },
        Claim {
            name: "IMC VA, Table I, f_ff 50 Hz",
            paper: "Fig. stab_ap2 (a)",
            asserts: "every segment decays; final P, Q within 1 % of 0.5 / 0.3 pu",
            test: Test::TimeDomain(TimeDomain {
                scenario: "sim-imc-ff50.toml",
                segments: &[Stable, Stable, Stable],
                final_pq_within: Some(0.01),
                bumpless: None,
            }),
        },
        Claim {
            name: "IMC VA, Table I, f_ff 1500 Hz",
            paper: "Fig. stab_ap2 (b)",
            asserts: "every segment decays; final P, Q within 1 % of 0.5 / 0.3 pu",
            test: Test::TimeDomain(TimeDomain {
                scenario: "sim-imc-ff1500.toml",
                segments: &[Stable, Stable, Stable],
                final_pq_within: Some(0.01),
                bumpless: None,
            }),
        },
        Claim {
            name: "IMC VA, Table I, f_ff stepped online 50 -> 1500 Hz (with probe)",
            paper: "beyond the paper",
            asserts: "stable before and after the online retune, probed at the step",
            test: Test::TimeDomain(TimeDomain {
                scenario: "sim-imc-ff-step.toml",
                segments: &[Stable, Stable, Stable],
                final_pq_within: Some(0.01),
                bumpless: None,
            }),
        },
        Claim {
            name: "IMC VA, Table I, f_ff stepped online, bumpless",
            paper: "beyond the paper",
            asserts: "stable before and after; peak |i_dq - i_dq(t_step-)| over 0.2 s after the step (no probe) below 0.05 pu",
            test: Test::TimeDomain(TimeDomain {
                scenario: "claims/imc-ff-retune.toml",
                segments: &[Stable, Stable, Stable, Stable],
                final_pq_within: Some(0.01),
                // 0.2 s: the current loop (200 Hz), the VA (L_v/R_v = 6.4 ms)
                // and one outer-loop time constant (1/(2 pi 5 Hz) = 32 ms)
                // several times over.
                bumpless: Some(Bumpless {
                    window_s: 0.2,
                    max_deviation_pu: 0.05,
                }),
            }),
        },
        // --- Table II 5 kW, time domain and Nyquist ------------------------------
        Claim {
            name: "conventional VA, Table II 5 kW, f_ff 150 -> 1500 Hz and back",
            paper: "Fig. exp_scope (a)",
            asserts: "stable at 150 Hz, unstable after the step to 1500 Hz, stable again after the step back",
            test: Test::TimeDomain(TimeDomain {
                scenario: "lab-conv-ff-step.toml",
                segments: &[Stable, Stable, Unstable, Stable],
                final_pq_within: None,
                bumpless: None,
            }),
        },
        Claim {
            name: "conventional VA, Table II 5 kW, Nyquist at f_ff 1500 Hz",
            paper: "Fig. exp_ap1_nyq",
            asserts: "L_m encircles -1",
            test: Test::Nyquist(NyquistClaim {
                scenario: "lab-conv-ff-step.toml",
                f_ff_hz: 1500.0,
                encircles: true,
            }),
        },
        Claim {
            name: "conventional VA, Table II 5 kW, Nyquist at f_ff 150 Hz",
            paper: "Fig. exp_ap1_nyq",
            asserts: "L_m does not encircle -1",
            test: Test::Nyquist(NyquistClaim {
                scenario: "lab-conv-ff-step.toml",
                f_ff_hz: 150.0,
                encircles: false,
            }),
        },
        Claim {
            name: "IMC VA, Table II 5 kW, f_ff 150 Hz",
            paper: "Fig. exp_scope (c)",
            asserts: "every segment decays; final P, Q within 1 %",
            test: Test::TimeDomain(TimeDomain {
                scenario: "lab-imc-ff150.toml",
                segments: &[Stable, Stable],
                final_pq_within: Some(0.01),
                bumpless: None,
            }),
        },
        Claim {
            name: "IMC VA, Table II 5 kW, f_ff 1500 Hz",
            paper: "Fig. exp_scope (b)",
            asserts: "every segment decays; final P, Q within 1 %",
            test: Test::TimeDomain(TimeDomain {
                scenario: "lab-imc-ff1500.toml",
                segments: &[Stable, Stable],
                final_pq_within: Some(0.01),
                bumpless: None,
            }),
        },
        Claim {
            name: "IMC VA, Table II 5 kW, Nyquist at f_ff 150 Hz",
            paper: "Fig. exp_ap2_nyq",
            asserts: "L_m does not encircle -1",
            test: Test::Nyquist(NyquistClaim {
                scenario: "lab-imc-ff150.toml",
                f_ff_hz: 150.0,
                encircles: false,
            }),
        },
        Claim {
            name: "IMC VA, Table II 5 kW, Nyquist at f_ff 1500 Hz",
            paper: "Fig. exp_ap2_nyq",
            asserts: "L_m does not encircle -1",
            test: Test::Nyquist(NyquistClaim {
                scenario: "lab-imc-ff1500.toml",
                f_ff_hz: 1500.0,
                encircles: false,
            }),
        },
        // --- Analytic ------------------------------------------------------------
        Claim {
            name: "IMC admittance equals the target without delay",
            paper: "Section IV-A, eq. Gvreg_prop",
            asserts: "Y_inner = Y_v (eq. yv) over 1 Hz-2 kHz to 1e-9, f_ff off, 50 Hz, 1500 Hz, unfiltered",
            test: Test::ImcTarget(ImcTarget {
                scenario: "sim-imc-ff50.toml",
                f_ff_hz: &[0.0, 50.0, 1500.0, f64::INFINITY],
                f_min_hz: 1.0,
                f_max_hz: 2000.0,
                n: 400,
                max_rel_error: 1e-9,
            }),
        },
        Claim {
            name: "passivity: conventional VA, f_ff 1500 Hz, active at the grid anti-resonance",
            paper: "Fig. lamda_ap12 (a)",
            asserts: "lambda_min < 0 at f_gres -+ 50 Hz (dq), tau_d 375 us",
            test: Test::Passivity(Passivity {
                scenario: "sim-conv-ff-step.toml",
                f_ff: FfSet::List(&[1500.0]),
                at: At::GridResonanceSidebands { offset_hz: 50.0 },
                sign: Sign::Negative,
            }),
        },
        Claim {
            name: "passivity: conventional VA, f_ff 50 Hz, passive at the grid anti-resonance",
            paper: "Fig. lamda_ap12 (a)",
            asserts: "lambda_min > 0 at f_gres -+ 50 Hz (dq), tau_d 375 us",
            test: Test::Passivity(Passivity {
                scenario: "sim-conv-ff-step.toml",
                f_ff: FfSet::List(&[50.0]),
                at: At::GridResonanceSidebands { offset_hz: 50.0 },
                sign: Sign::Positive,
            }),
        },
        Claim {
            name: "passivity: IMC VA passive over 100-1000 Hz for all 25 f_ff",
            paper: "Figs. sweep_2 (b), lamda_ap12 (b)",
            asserts: "lambda_min > 0 over 100-1000 Hz for 25 f_ff log-spaced over 1-2000 Hz, tau_d 375 us",
            test: Test::Passivity(Passivity {
                scenario: "sim-imc-ff50.toml",
                f_ff: FfSet::LogSpaced {
                    f_min_hz: 1.0,
                    f_max_hz: 2000.0,
                    n: 25,
                },
                at: At::Band {
                    f_min_hz: 100.0,
                    f_max_hz: 1000.0,
                    n: 400,
                },
                sign: Sign::Positive,
            }),
        },
        agreement("simulation and analytic model agree: Table I, conventional VA, f_ff 1500 Hz", "sim-conv-ff-step.toml", 1500.0, 400.0),
        agreement("simulation and analytic model agree: Table I, conventional VA, f_ff 50 Hz", "sim-conv-ff-step.toml", 50.0, 400.0),
        agreement("simulation and analytic model agree: Table I, IMC VA, f_ff 1500 Hz", "sim-imc-ff50.toml", 1500.0, 400.0),
        agreement("simulation and analytic model agree: Table I, IMC VA, f_ff 50 Hz", "sim-imc-ff50.toml", 50.0, 400.0),
        agreement("simulation and analytic model agree: Table II 5 kW, conventional VA, f_ff 1500 Hz", "lab-conv-ff-step.toml", 1500.0, 5000.0),
        agreement("simulation and analytic model agree: Table II 5 kW, IMC VA, f_ff 150 Hz", "lab-imc-ff150.toml", 150.0, 5000.0),
        agreement("simulation and analytic model agree: Table I with an LCL filter, IMC VA, f_ff 50 Hz", "lcl-imc-ff50.toml", 50.0, 400.0),
        // --- Verdicts agree, per scenario ---------------------------------------
        verdicts_agree("sim-conv-ff-step.toml"),
        verdicts_agree("sim-conv-ff50.toml"),
        verdicts_agree("sim-conv-ff1500.toml"),
        verdicts_agree("sim-imc-ff50.toml"),
        verdicts_agree("sim-imc-ff1500.toml"),
        verdicts_agree("sim-imc-ff-step.toml"),
        verdicts_agree("lab-conv-ff-step.toml"),
        verdicts_agree("lab-imc-ff150.toml"),
        verdicts_agree("lab-imc-ff1500.toml"),
        verdicts_agree("lcl-conv-ff1500.toml"),
        verdicts_agree("lcl-imc-ff50.toml"),
        verdicts_agree("lcl-cg-conv-ff1500.toml"),
        verdicts_agree("lcl-cg-imc-ff1500.toml"),
];

/// The analytic rows: milliseconds each.
#[test]
fn paper_claims_frequency_domain() {
    let mut runner = Runner::new();
    let results: Vec<_> = CLAIMS
        .iter()
        .filter(|c| !c.simulates())
        .map(|c| runner.run(c))
        .collect();
    assert_all_passed("paper claims, frequency domain", &results);
}

/// The rows that simulate (Table I at 4 kHz, Table II at 50 kHz, release).
#[test]
fn paper_claims_time_domain() {
    let mut runner = Runner::new();
    let results: Vec<_> = CLAIMS
        .iter()
        .filter(|c| c.simulates())
        .map(|c| runner.run(c))
        .collect();
    assert_all_passed("paper claims, time domain", &results);
}
