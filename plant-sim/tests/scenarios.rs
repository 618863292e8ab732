//! The paper's time-domain claims, one row each, checked on full runs of the
//! scenario files (the firmware's f32 controller against the averaged plant).
//! Every verdict comes from the simulated dq signals (see
//! `plant_sim::engine::summary`), never from the scenario's expectation.

use plant_sim::engine::summary::{summarise, Segment, Summary};
use plant_sim::engine::trace::Trace;
use plant_sim::engine::Engine;
use plant_sim::scenario::Scenario;
use std::path::Path;

fn run<T: gfm_firmware::Real>(name: &str) -> Summary {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../params/scenarios/{name}.toml"));
    let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut engine = Engine::<T>::new(&s).unwrap();
    let mut trace = Trace::new(s.ts_s(), 1_000_000, s.ticks());
    engine.run(|e| trace.record(e)).unwrap();
    summarise(&s, &trace, "test")
}

/// What a segment must show.
#[derive(Clone, Copy, Debug)]
enum Expect {
    /// Stable (decaying, or nothing above the floor).
    Stable,
    /// Unstable, with a detected oscillation in `[lo, hi]` Hz (dq).
    Unstable { lo_hz: f64, hi_hz: f64 },
}

/// One claim: a scenario, what each segment starting at `t_s` must show, and
/// whether P and Q must end within 1 % of their references.
struct Claim {
    scenario: &'static str,
    source: &'static str,
    segments: &'static [(f64, Expect)],
    final_within_1_percent: bool,
}

const TABLE_I_110_HZ: Expect = Expect::Unstable {
    lo_hz: 100.0,
    hi_hz: 125.0,
};

const CLAIMS: &[Claim] = &[
    Claim {
        scenario: "sim-conv-ff-step",
        source: "Fig. destab_ap1: stable with f_ff = 50 Hz, a growing ~110 Hz (dq) oscillation after the step to 1500 Hz",
        segments: &[(1.0, Expect::Stable), (2.0, Expect::Stable), (4.0, TABLE_I_110_HZ)],
        final_within_1_percent: false,
    },
    Claim {
        scenario: "sim-conv-ff50",
        source: "Fig. lamda_ap12 (a): lambda_min > 0 at f_gres +- 50 Hz with f_ff = 50 Hz",
        segments: &[(1.0, Expect::Stable), (2.0, Expect::Stable), (4.0, Expect::Stable)],
        final_within_1_percent: true,
    },
    Claim {
        scenario: "sim-conv-ff1500",
        source: "Fig. lamda_ap12 (a): lambda_min < 0 at f_gres +- 50 Hz with f_ff = 1500 Hz",
        segments: &[(1.0, TABLE_I_110_HZ), (2.0, TABLE_I_110_HZ), (4.0, TABLE_I_110_HZ)],
        final_within_1_percent: false,
    },
    Claim {
        scenario: "sim-imc-ff50",
        source: "Fig. stab_ap2 (a): IMC VA stable with f_ff = 50 Hz",
        segments: &[(1.0, Expect::Stable), (2.0, Expect::Stable), (4.0, Expect::Stable)],
        final_within_1_percent: true,
    },
    Claim {
        scenario: "sim-imc-ff1500",
        source: "Fig. stab_ap2 (b): IMC VA stable with f_ff = 1500 Hz",
        segments: &[(1.0, Expect::Stable), (2.0, Expect::Stable), (4.0, Expect::Stable)],
        final_within_1_percent: true,
    },
    Claim {
        scenario: "sim-imc-ff-step",
        source: "beyond the paper: IMC VA retuned online from 50 Hz to 1500 Hz stays stable",
        segments: &[(1.0, Expect::Stable), (2.0, Expect::Stable), (4.0, Expect::Stable)],
        final_within_1_percent: true,
    },
    Claim {
        scenario: "lab-conv-ff-step",
        source: "Fig. exp_scope (a): unstable with f_ff = 1500 Hz, stable again back at 150 Hz",
        segments: &[
            (1.5, Expect::Stable),
            (2.5, Expect::Stable),
            (3.0, Expect::Unstable { lo_hz: 150.0, hi_hz: 1000.0 }),
            (4.0, Expect::Stable),
        ],
        final_within_1_percent: false,
    },
    Claim {
        scenario: "lab-imc-ff150",
        source: "Fig. exp_scope (c): IMC VA stable with f_ff = 150 Hz",
        segments: &[(1.5, Expect::Stable), (2.5, Expect::Stable)],
        final_within_1_percent: true,
    },
    Claim {
        scenario: "lab-imc-ff1500",
        source: "Fig. exp_scope (b): IMC VA stable with f_ff = 1500 Hz",
        segments: &[(1.5, Expect::Stable), (2.5, Expect::Stable)],
        final_within_1_percent: true,
    },
];

/// Whether `seg` shows what `want` asks.
fn holds(seg: &Segment, want: Expect) -> bool {
    match want {
        Expect::Stable => seg.stable == Some(true),
        Expect::Unstable { lo_hz, hi_hz } => {
            seg.stable == Some(false)
                && seg.detected
                && seg
                    .dominant_hz
                    .is_some_and(|f| (lo_hz..=hi_hz).contains(&f))
        }
    }
}

/// What a failed claim on `seg` says.
fn failure(claim: &Claim, seg: &Segment, want: Expect) -> String {
    format!(
        "expected {want:?}: {} [{} s, {} s) ({}): stable = {:?}, {:?} Hz, growth {:?} 1/s, max amplitude {:?} pu, saturated {}, tripped {}",
        claim.scenario,
        seg.t_start_s,
        seg.t_end_s,
        claim.source,
        seg.stable,
        seg.dominant_hz,
        seg.growth_per_s,
        seg.max_amplitude_pu,
        seg.saturated,
        seg.tripped
    )
}

fn check(claim: &Claim, summary: &Summary) -> Vec<String> {
    let mut failures = Vec::new();
    for &(t, want) in claim.segments {
        match summary
            .segments
            .iter()
            .find(|s| (s.t_start_s - t).abs() < 1e-9)
        {
            Some(seg) if !holds(seg, want) => failures.push(failure(claim, seg, want)),
            Some(_) => {}
            None => failures.push(format!("{}: no segment starts at {t} s", claim.scenario)),
        }
    }
    if claim.final_within_1_percent {
        let f = &summary.final_;
        if (f.p_pu - f.p_r_pu).abs() > 0.01 * f.p_r_pu.abs()
            || (f.q_pu - f.q_r_pu).abs() > 0.01 * f.q_r_pu.abs()
        {
            failures.push(format!(
                "{}: final P = {}, Q = {} not within 1 % of {}, {}",
                claim.scenario, f.p_pu, f.q_pu, f.p_r_pu, f.q_r_pu
            ));
        }
    }
    failures
}

#[test]
fn the_papers_time_domain_claims_hold() {
    let mut failures = Vec::new();
    for claim in CLAIMS {
        let summary = run::<f32>(claim.scenario);
        for seg in &summary.segments {
            eprintln!(
                "{:18} [{:4}, {:4}) stable {:5?} f {:8.2} Hz growth {:10.3} 1/s  {}",
                claim.scenario,
                seg.t_start_s,
                seg.t_end_s,
                seg.stable,
                seg.dominant_hz.unwrap_or(f64::NAN),
                seg.growth_per_s.unwrap_or(f64::NAN),
                seg.event.as_deref().unwrap_or("")
            );
        }
        failures.extend(check(claim, &summary));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_conventional_instability_grows_at_about_110_hz_in_f32_and_f64_alike() {
    let (a, b) = (
        run::<f32>("sim-conv-ff-step"),
        run::<f64>("sim-conv-ff-step"),
    );
    let (sa, sb) = (&a.segments[2], &b.segments[2]);
    let (fa, fb) = (sa.dominant_hz.unwrap(), sb.dominant_hz.unwrap());
    let (ga, gb) = (sa.growth_per_s.unwrap(), sb.growth_per_s.unwrap());
    assert!(
        (fa - fb).abs() < 0.5 && (ga - gb).abs() < 0.2 * ga.abs(),
        "f32 {fa} Hz {ga}/s, f64 {fb} Hz {gb}/s"
    );
    assert!(ga > 1.0, "growth {ga}/s");
    // The envelope fit, an independent method, agrees on the sign.
    assert!(sa.envelope_growth_per_s.is_some_and(|g| g > 0.0), "{sa:?}");
}
