//! Processor-in-the-loop on QEMU's Cortex-M4F (`docs/pil.md`).
//!
//! Three tables, one loop each, every row a plant-sim scenario (`params/pil/`,
//! `params/scenarios/`) run by plant-sim's engine: the bit-exactness rows
//! replay long closed-loop recordings with grid, dc-link and sensor events
//! on the image and compare every output bit with the host's
//! `Controller<f32>`; the closed-loop rows
//! run plant-sim scenarios with the image in the loop, tick by tick, and
//! compare the verdicts with the host's; the cost rows time every tick of a
//! shorter run that passes through normal operation, current limiting and a
//! fault, and hold the IMC tick to its instruction budget.
//!
//! Skipped (with a message) when QEMU or the thumbv7em target is missing,
//! unless `CI` is set: then it fails.

use gfm_firmware::{Params, Status};
use hil_tests::pil::closed_loop::{self, ClosedLoop};
use hil_tests::pil::protocol::{op, HostBench, Machine, Record, Request};
use hil_tests::pil::{
    first_mismatch, Case, CostReport, Pil, Recording, Timing, CALIBRATION_LOOPS, REPEATS,
};
use hil_tests::PilError;
use plant_sim::engine::summary::{Segment, Summary};
use plant_sim::scenario::Scenario;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Most instructions one IMC tick may take, whatever the case.
const IMC_BUDGET_INSTRUCTIONS: u32 = 730;

/// Fewest ticks of a bit-exactness run.
const BIT_EXACT_MIN_TICKS: usize = 20_000;

/// The override that picks the conventional VA design (the files' is IMC).
const CONVENTIONAL: &[&str] = &["converter.va=conventional"];

/// The bit-exactness table: a scenario of `params/` and the overrides of
/// the row, recorded on the host (plant-sim's engine, the host's
/// controller in the loop) and replayed on the image.
///
/// `pil/bit-exact-*` are 24 000 ticks through every kind of event the
/// controller meets, at fixed fractions of the run: an `f_ff` retune (50
/// or 150 Hz to 1.5 kHz), a phase jump, a sag, new references, a dc-link
/// dip (voltage limiting), a NaN current sample (fault, latched), reset +
/// enable, and retunes through every feedforward mode; on Table I and
/// Table II (5 kW) with either VA design, and on a user's own converter
/// (10 kW, 400 V, 20 kHz, IMC, delay compensation), which travels as
/// parameter words (`LOAD_PARAMS`). The paper's scenarios follow: Table I
/// conventional and IMC with an online `f_ff` retune (24 000 ticks each),
/// Table II 5 kW conventional with two retunes (250 000 ticks).
const BIT_EXACT_ROWS: [(&str, &[&str]); 8] = [
    ("pil/bit-exact-table-i", &[]),
    ("pil/bit-exact-table-i", CONVENTIONAL),
    ("pil/bit-exact-table-ii-5kw", &[]),
    ("pil/bit-exact-table-ii-5kw", CONVENTIONAL),
    ("pil/bit-exact-user", &[]),
    ("scenarios/sim-conv-ff-step", &[]),
    ("scenarios/sim-imc-ff-step", &[]),
    ("scenarios/lab-conv-ff-step", &[]),
];

/// Timing is on from this fraction of a cost run (after the start-up).
const COST_TIMING_FROM: f64 = 0.05;

/// The cost table: name, a scenario of `params/pil/`, its overrides, the
/// instruction budget. `pil/cost-*` are 1600 ticks through normal
/// operation, a deep sag that saturates the current reference, within it a
/// dc-link dip that saturates the voltage reference too, a NaN current
/// sample (fault, latched) and reset + enable (whose first tick primes the
/// filters).
const COST_ROWS: [(&str, &str, &[&str], Option<u32>); 7] = [
    (
        "Table I, IMC",
        "pil/cost-table-i",
        &[],
        Some(IMC_BUDGET_INSTRUCTIONS),
    ),
    (
        "Table I, conventional",
        "pil/cost-table-i",
        CONVENTIONAL,
        None,
    ),
    (
        "Table II 5 kW, IMC",
        "pil/cost-table-ii-5kw",
        &[],
        Some(IMC_BUDGET_INSTRUCTIONS),
    ),
    (
        "Table II 5 kW, conventional",
        "pil/cost-table-ii-5kw",
        CONVENTIONAL,
        None,
    ),
    (
        "Table II 5 kW, IMC, delay compensation",
        "pil/cost-table-ii-5kw",
        &["converter.delay_compensation=true"],
        Some(IMC_BUDGET_INSTRUCTIONS),
    ),
    (
        "Table II 5 kW, conventional, delay compensation",
        "pil/cost-table-ii-5kw",
        &[
            "converter.va=conventional",
            "converter.delay_compensation=true",
        ],
        None,
    ),
    (
        "user's converter (10 kW, 400 V, 20 kHz), IMC, delay compensation",
        "pil/cost-user",
        &[],
        Some(IMC_BUDGET_INSTRUCTIONS),
    ),
];

/// `params/NAME.toml` with `overrides`.
fn load(name: &str, overrides: &[&str]) -> Scenario {
    closed_loop::load(name, overrides).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// A row's name in reports: the file and its overrides, as for `plant-sim run`.
fn row_name(name: &str, overrides: &[&str]) -> String {
    std::iter::once(name.to_string())
        .chain(overrides.iter().map(|o| format!("--set {o}")))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `s` played on the host (plant-sim's engine with the protocol's
/// `Machine` in the loop) with the harness's `(tick, request)`s: the
/// requests for the image and the host's replies.
fn record(s: &Scenario, harness: &[(u64, Request)]) -> Recording {
    let cl = closed_loop::run_with(s, &mut Machine::new(HostBench), "f32", harness)
        .unwrap_or_else(|e| panic!("{}: {e}", s.file.display()));
    // The protocol's controller is the engine's, tick for tick.
    assert_eq!(
        cl.differing_ticks,
        0,
        "{}: {:?}",
        s.file.display(),
        cl.first_difference
    );
    cl.recording
}

/// A cost row's recording: timing on from [`COST_TIMING_FROM`] of the run.
fn cost_recording(file: &str, overrides: &[&str]) -> Recording {
    let s = load(file, overrides);
    let from = (COST_TIMING_FROM * s.ticks() as f64).round() as u64;
    record(&s, &[(from, Request::Timing { repeats: REPEATS })])
}

/// The image's replies of one session, or why it failed.
type Session = Result<Vec<Record>, PilError>;

/// Runs `recordings` on the image, one QEMU session per core at a time.
fn run_all(pil: &Pil, recordings: &[Recording]) -> Vec<Vec<Record>> {
    let workers = std::thread::available_parallelism()
        .map_or(2, |n| n.get())
        .min(recordings.len());
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Session>>> = Mutex::new(vec![None; recordings.len()]);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(rec) = recordings.get(k) else { break };
                let r = pil.run(&rec.requests);
                results.lock().expect("a session thread panicked")[k] = Some(r);
            });
        }
    });
    let results = results.into_inner().expect("a session thread panicked");
    results
        .into_iter()
        .map(|r| {
            r.expect("every session ran")
                .unwrap_or_else(|e| panic!("{e}"))
        })
        .collect()
}

#[test]
fn image_outputs_match_the_host_bit_for_bit() {
    let Some(pil) = Pil::get() else { return };
    let (names, recordings): (Vec<String>, Vec<Recording>) = BIT_EXACT_ROWS
        .iter()
        .map(|&(file, sets)| (row_name(file, sets), record(&load(file, sets), &[])))
        .unzip();
    let actual = run_all(pil, &recordings);
    let mut failures = Vec::new();
    for ((name, rec), act) in names.iter().zip(&recordings).zip(&actual) {
        assert!(
            rec.ticks() >= BIT_EXACT_MIN_TICKS,
            "{name}: only {} ticks",
            rec.ticks()
        );
        if name.starts_with("pil/") {
            // The events reached the controller: it tripped and was restarted.
            assert!(rec.cases().contains_key(&Case::Fault), "{name}: no fault");
            assert!(rec.requests.contains(&Request::Reset), "{name}: no reset");
        }
        match first_mismatch(rec, act) {
            None => {
                let cases: Vec<String> = rec
                    .cases()
                    .iter()
                    .map(|(c, n)| format!("{} {n}", c.name()))
                    .collect();
                let retunes = rec
                    .requests
                    .iter()
                    .filter(|r| matches!(r, Request::SetFeedforward(_)))
                    .count();
                println!(
                    "{name}: {} ticks bit-exact, {retunes} f_ff retunes ({})",
                    rec.ticks(),
                    cases.join(", ")
                );
            }
            Some(m) => failures.push(format!("{name}: first difference at {m}")),
        }
    }
    assert!(
        failures.is_empty(),
        "image and host differ:\n{}",
        failures.join("\n")
    );
}

/// What the analysis must say about one segment of a closed-loop run.
#[derive(Clone, Copy, Debug)]
enum Verdict {
    /// Stable (no oscillation above the floor, or a decaying one).
    Stable,
    /// Unstable, the dominant oscillation in this band of dq frequencies \[Hz\].
    Unstable(f64, f64),
}

/// The closed-loop table: a scenario of `params/scenarios/`, run in full
/// (6 s, 24 000 ticks at 4 kHz) by plant-sim's engine with the image's
/// controller in the loop, tick by tick, and the verdict of every analysed
/// segment. The host-only run must give these verdicts and the PIL run the
/// very same summary. Fig. destab_ap1 turns unstable at the `f_ff` step
/// (the 160 Hz anti-resonance, at 110 Hz in dq), Fig. stab_ap2 (b) stays
/// stable.
const CLOSED_LOOP_ROWS: [(&str, &[Verdict]); 2] = [
    (
        "sim-conv-ff-step",
        &[
            Verdict::Stable,
            Verdict::Stable,
            Verdict::Unstable(100.0, 125.0),
        ],
    ),
    (
        "sim-imc-ff1500",
        &[Verdict::Stable, Verdict::Stable, Verdict::Stable],
    ),
];

/// Simulated time a closed-loop run must cover after its last event \[s\].
const CLOSED_LOOP_AFTER_LAST_EVENT_S: f64 = 0.5;

/// A segment's verdict, as `plant-sim run` prints it.
fn verdict_text(s: &Segment) -> String {
    let stable = match s.stable {
        Some(true) => "stable",
        Some(false) => "UNSTABLE",
        None => "not analysed",
    };
    match (s.detected, s.dominant_hz, s.growth_per_s) {
        (true, Some(f), Some(g)) => format!("{stable} {f:.2} Hz {g:+.3}/s"),
        _ => stable.to_string(),
    }
}

/// How `seg` misses the verdict `want`, if it does.
fn verdict_miss(who: &str, seg: &Segment, want: Verdict) -> Option<String> {
    let ok = match want {
        Verdict::Stable => seg.stable == Some(true),
        Verdict::Unstable(lo, hi) => {
            seg.stable == Some(false) && seg.dominant_hz.is_some_and(|f| (lo..=hi).contains(&f))
        }
    };
    (!ok).then(|| {
        format!(
            "{who}: segment from {} s: {} (want {want:?})",
            seg.t_start_s,
            verdict_text(seg)
        )
    })
}

/// The host-only summary and the PIL run (with its wall time) of one row.
fn closed_loop_row(pil: &Pil, name: &str) -> Result<(Summary, ClosedLoop, Duration), PilError> {
    let s = closed_loop::scenario(name)?;
    let (_, host) = closed_loop::on_host(&s)?;
    let started = Instant::now();
    let mut link = pil.lock_step()?;
    let cl = closed_loop::run(&s, &mut link, "f32 on the Cortex-M4F (QEMU)")?;
    link.finish()?;
    Ok((host, cl, started.elapsed()))
}

#[test]
fn closed_loop_pil_gives_the_hosts_verdicts_tick_for_tick() {
    let Some(pil) = Pil::get() else { return };
    // One QEMU session per row, side by side.
    let runs: Vec<Result<_, PilError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = CLOSED_LOOP_ROWS
            .iter()
            .map(|&(name, _)| scope.spawn(move || closed_loop_row(pil, name)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    let mut failures = Vec::new();
    for ((name, want), run) in CLOSED_LOOP_ROWS.iter().zip(runs) {
        let (host, cl, wall) = match run {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("{name}: {e}"));
                continue;
            }
        };
        let pil_run = &cl.summary;
        let ticks = cl.recording.ticks();
        println!(
            "{name}: {ticks} ticks ({} s) in lock step, {:.2} s wall ({:.0} ticks/s), \
             {} ticks whose outputs differ from the host's",
            pil_run.duration_s,
            wall.as_secs_f64(),
            ticks as f64 / wall.as_secs_f64(),
            cl.differing_ticks
        );
        println!("  segment [s]     host                        image                       event");
        for (h, p) in host.segments.iter().zip(&pil_run.segments) {
            println!(
                "  {:5.2} .. {:5.2}  {:<27} {:<27} {}",
                p.t_start_s,
                p.t_end_s,
                verdict_text(h),
                verdict_text(p),
                p.event.as_deref().unwrap_or("(start)")
            );
        }
        let last_event_s = closed_loop::scenario(name)
            .unwrap_or_else(|e| panic!("{e}"))
            .events
            .iter()
            .map(|e| e.t_s)
            .fold(0.0, f64::max);
        if pil_run.duration_s - last_event_s < CLOSED_LOOP_AFTER_LAST_EVENT_S {
            failures.push(format!("{name}: too short after its last event"));
        }
        if cl.differing_ticks != 0 {
            failures.push(format!(
                "{name}: {} ticks differ, the first: {:?}",
                cl.differing_ticks, cl.first_difference
            ));
        }
        if host.segments.len() != want.len() {
            failures.push(format!(
                "{name}: {} segments, the table has {}",
                host.segments.len(),
                want.len()
            ));
        }
        for (seg, &w) in host.segments.iter().zip(want.iter()) {
            failures.extend(verdict_miss(&format!("{name} on the host"), seg, w));
        }
        for (seg, &w) in pil_run.segments.iter().zip(want.iter()) {
            failures.extend(verdict_miss(&format!("{name} with the image"), seg, w));
        }
        let same = pil_run.segments == host.segments
            && pil_run.fault == host.fault
            && pil_run.first_limiting_s == host.first_limiting_s
            && pil_run.final_ == host.final_;
        if !same {
            failures.push(format!(
                "{name}: the summaries differ:\nhost:  {host:?}\nimage: {pil_run:?}"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The cost runs, once per test process (two tests read them).
fn cost_reports() -> &'static [(CostReport, Option<u32>)] {
    static REPORTS: OnceLock<Vec<(CostReport, Option<u32>)>> = OnceLock::new();
    REPORTS.get_or_init(|| {
        let Some(pil) = Pil::get() else {
            return Vec::new();
        };
        let recordings: Vec<Recording> = COST_ROWS
            .iter()
            .map(|&(_, file, sets, _)| {
                let mut rec = cost_recording(file, sets);
                // Calibrate SysTick in the same session, before the run.
                let calibration = CALIBRATION_LOOPS.map(|n| Request::Calibrate { n });
                rec.requests.splice(0..0, calibration);
                rec.expected.splice(0..0, calibration.map(|_| [0; 8]));
                rec
            })
            .collect();
        let actual = run_all(pil, &recordings);
        let mut reports = Vec::new();
        for ((&(name, _, _, budget), rec), act) in COST_ROWS.iter().zip(&recordings).zip(&actual) {
            let k = Timing::instructions_per_count(&act[0], &act[1]);
            assert!(
                (k - 40.0).abs() < 1e-3,
                "{name}: SysTick calibration gave {k} instructions per count"
            );
            // The timed replay must still be the host's, bit for bit.
            let replay = Recording {
                requests: rec.requests[2..].to_vec(),
                expected: rec.expected[2..].to_vec(),
            };
            if let Some(m) = first_mismatch(&replay, &act[2..]) {
                panic!("{name}: timed run differs from the host at {m}");
            }
            reports.push((CostReport::new(name, &replay, &act[2..], k), budget));
        }
        let text: String = reports.iter().map(|(r, _)| r.table() + "\n").collect();
        println!("instructions per tick (exact, {REPEATS} repeats per tick):\n\n{text}");
        let _ = std::fs::write(hil_tests::pil::target_dir().join("cost-report.md"), &text);
        reports
    })
}

#[test]
fn instructions_per_tick_are_reported_for_every_case() {
    if Pil::get().is_none() {
        return;
    }
    for (r, _) in cost_reports() {
        for case in [
            Case::FirstTick,
            Case::Normal,
            Case::CurrentLimiting,
            Case::Fault,
        ] {
            let c = r
                .case(case)
                .unwrap_or_else(|| panic!("{}: no {} tick was timed", r.name, case.name()));
            assert!(
                c.ticks > 0 && c.max >= c.min && c.min > 0,
                "{}: {}: {c:?}",
                r.name,
                case.name()
            );
        }
        assert!(r.timing.error_bound() < 0.5, "{}: counts not exact", r.name);
    }
    // The costliest case (both limits, two square roots) is reached at
    // least in the budgeted Table II rows.
    let both = cost_reports()
        .iter()
        .filter(|(r, b)| b.is_some() && r.case(Case::BothLimiting).is_some())
        .count();
    assert!(
        both > 0,
        "no budgeted run timed a tick with both limits active"
    );
}

#[test]
fn imc_tick_fits_its_instruction_budget_in_the_worst_case() {
    if Pil::get().is_none() {
        return;
    }
    let mut over = Vec::new();
    for (r, budget) in cost_reports() {
        if let Some(b) = budget {
            if r.worst() > *b {
                over.push(format!(
                    "{}: worst tick {} instructions > {b}\n{}",
                    r.name,
                    r.worst(),
                    r.table()
                ));
            }
        }
    }
    assert!(over.is_empty(), "over budget:\n{}", over.join("\n"));
}

#[test]
fn lock_step_gives_the_batch_replies_and_instruction_counts() {
    let Some(pil) = Pil::get() else { return };
    // A timed cost run (normal, limiting, fault, reset and enable), once
    // as a file and once tick by tick through the pipes.
    let (name, file, sets, _) = COST_ROWS[2];
    let rec = cost_recording(file, sets);
    let batch = pil.run(&rec.requests).unwrap_or_else(|e| panic!("{e}"));
    let mut link = pil.lock_step().unwrap_or_else(|e| panic!("{e}"));
    let (mut piped, mut pending) = (Vec::new(), Vec::new());
    for r in &rec.requests {
        pending.push(*r);
        if matches!(r, Request::Tick(_) | Request::End) {
            piped.extend(link.exchange(&pending).unwrap_or_else(|e| panic!("{e}")));
            pending.clear();
        }
    }
    link.finish().unwrap_or_else(|e| panic!("{e}"));
    let as_batch = Recording {
        requests: rec.requests.clone(),
        expected: batch.clone(),
    };
    if let Some(m) = first_mismatch(&as_batch, &piped) {
        panic!("{name}: lock step differs from the batch at {m}");
    }
    // Raw SysTick counts may differ by one (the harness runs other code
    // between ticks), the instructions per tick may not.
    let batch_cost = CostReport::new(name, &rec, &batch, 40.0);
    let piped_cost = CostReport::new(name, &rec, &piped, 40.0);
    assert_eq!(batch_cost.cases, piped_cost.cases);
    assert!(batch_cost.case(Case::Normal).is_some_and(|c| c.ticks > 500));
    println!(
        "{name}: {} requests, lock step = batch, instruction counts included",
        rec.requests.len()
    );
}

#[test]
fn systick_counts_one_per_40_instructions_under_icount() {
    let Some(pil) = Pil::get() else { return };
    let loops = [1_000_000, 2_000_000, 4_000_000];
    let mut requests: Vec<Request> = loops.iter().map(|&n| Request::Calibrate { n }).collect();
    requests.push(Request::End);
    let replies = pil.run(&requests).unwrap_or_else(|e| panic!("{e}"));
    for (pair, n) in replies.windows(2).zip(loops.windows(2)) {
        let k = Timing::instructions_per_count(&pair[0], &pair[1]);
        assert!((k - 40.0).abs() < 1e-3, "{n:?}: {k} instructions per count");
    }
    for (r, n) in replies.iter().zip(loops) {
        println!(
            "CALIBRATE {n}: {} SysTick counts for {} loop instructions",
            r[2],
            2 * n
        );
        // 2 n loop instructions and a few of set-up: within one count.
        let expected = f64::from(2 * n) / 40.0;
        assert!(
            (f64::from(r[2]) - expected).abs() <= 1.0,
            "CALIBRATE {n}: {} counts",
            r[2]
        );
    }
}

#[test]
fn image_runs_with_the_fpu_on_in_ieee_mode() {
    let Some(pil) = Pil::get() else { return };
    let replies = pil
        .run(&[Request::Info, Request::End])
        .unwrap_or_else(|e| panic!("{e}"));
    let info = replies[0];
    assert_eq!(info[0], op::INFO);
    let [size, cpacr, fpccr, fpdscr, fpscr, _calib] =
        [info[1], info[2], info[3], info[4], info[5], info[6]];
    println!(
        "size_of::<Controller<f32>>() = {size} B on the M4F ({} B on the host); \
         CPACR {cpacr:#010x}, FPCCR {fpccr:#010x}, FPDSCR {fpdscr:#010x}, FPSCR {fpscr:#010x}",
        std::mem::size_of::<gfm_firmware::Controller<f32>>()
    );
    // CP10 and CP11 full access: cortex-m-rt enabled the FPU before main.
    assert_eq!(cpacr >> 20 & 0xF, 0xF, "FPU not enabled");
    // Round to nearest, no flush-to-zero, no default NaN, in thread mode
    // and for handlers (FPDSCR): the same IEEE arithmetic as the host's SSE.
    let mode_bits = 0b1111 << 22;
    assert_eq!(fpscr & mode_bits, 0, "FPSCR {fpscr:#x}");
    assert_eq!(fpdscr & mode_bits, 0, "FPDSCR {fpdscr:#x}");
}

/// What the image must give for a floating-point probe.
#[derive(Clone, Copy, Debug)]
enum Expect {
    /// The host's bits.
    Host,
    /// These bits (the Arm architecture's result where x86 differs, or a
    /// non-default FPSCR mode the host does not run in).
    Arm(u32),
}

const FZ: u32 = 1 << 24;
const DN: u32 = 1 << 25;
/// The Arm default NaN (x86's is `0xffc0_0000`).
const ARM_DEFAULT_NAN: u32 = 0x7fc0_0000;

/// Edge cases of the FPU instructions and of the controller's scalar
/// functions: name, operation, operands as bits, FPSCR, expectation.
const FP_PROBES: [(&str, u32, [u32; 3], u32, Expect); 33] = {
    use hil_tests::pil::protocol::fp::*;
    const ONE: u32 = 0x3f80_0000;
    const MIN_SUB: u32 = 0x0000_0001;
    const QNAN: u32 = 0x7fc1_2345;
    const SNAN: u32 = 0x7f81_2345;
    const INF: u32 = 0x7f80_0000;
    const NEG_ZERO: u32 = 0x8000_0000;
    [
        ("add", ADD, [0x3f8c_cccd, 0x400c_cccd, 0], 0, Expect::Host),
        (
            "subnormal product",
            MUL,
            [0x1e3c_e508, 0x1e3c_e508, 0],
            0,
            Expect::Host,
        ),
        (
            "subnormal operands",
            ADD,
            [MIN_SUB, MIN_SUB, 0],
            0,
            Expect::Host,
        ),
        (
            "tiny before rounding, rounds to the least normal",
            MUL,
            [0x3f7f_ffff, 0x0080_0000, 0],
            0,
            Expect::Host,
        ),
        (
            "  same under FZ: flushed (tininess before rounding)",
            MUL,
            [0x3f7f_ffff, 0x0080_0000, 0],
            FZ,
            Expect::Arm(0),
        ),
        (
            "  a subnormal operand under FZ: flushed",
            ADD,
            [MIN_SUB, 0, 0],
            FZ,
            Expect::Arm(0),
        ),
        (
            "  a normal result under FZ: kept",
            MUL,
            [0x3f7f_ffff, 0x0100_0000, 0],
            FZ,
            Expect::Host,
        ),
        (
            "division by a subnormal",
            DIV,
            [ONE, MIN_SUB, 0],
            0,
            Expect::Host,
        ),
        (
            "square root of a subnormal",
            SQRT,
            [MIN_SUB, 0, 0],
            0,
            Expect::Host,
        ),
        (
            "square root, correctly rounded",
            SQRT,
            [0x4000_0000, 0, 0],
            0,
            Expect::Host,
        ),
        (
            "quiet NaN operand propagates",
            ADD,
            [QNAN, ONE, 0],
            0,
            Expect::Host,
        ),
        (
            "signalling NaN is quieted",
            ADD,
            [SNAN, ONE, 0],
            0,
            Expect::Host,
        ),
        (
            "  under DN: the default NaN",
            ADD,
            [QNAN, ONE, 0],
            DN,
            Expect::Arm(ARM_DEFAULT_NAN),
        ),
        (
            "invalid 0/0: default NaN",
            DIV,
            [0, 0, 0],
            0,
            Expect::Arm(ARM_DEFAULT_NAN),
        ),
        (
            "invalid inf - inf: default NaN",
            SUB,
            [INF, INF, 0],
            0,
            Expect::Arm(ARM_DEFAULT_NAN),
        ),
        (
            "invalid sqrt(-1): default NaN",
            SQRT,
            [0xbf80_0000, 0, 0],
            0,
            Expect::Arm(ARM_DEFAULT_NAN),
        ),
        (
            "vmla rounds the product (= c + a*b)",
            MLA,
            [0x3f80_0001, 0x3f80_0001, 0xbf80_0002],
            0,
            Expect::Host,
        ),
        (
            "vfma is fused (= mul_add)",
            FMA,
            [0x3f80_0001, 0x3f80_0001, 0xbf80_0002],
            0,
            Expect::Host,
        ),
        (
            "sqrt (libm / std)",
            REAL_SQRT,
            [0x4000_0000, 0, 0],
            0,
            Expect::Host,
        ),
        (
            "sqrt of a subnormal (libm / std)",
            REAL_SQRT,
            [MIN_SUB, 0, 0],
            0,
            Expect::Host,
        ),
        (
            "sqrt near the top (libm / std)",
            REAL_SQRT,
            [0x7f7f_ffff, 0, 0],
            0,
            Expect::Host,
        ),
        (
            "floor(-0.5)",
            REAL_FLOOR,
            [0xbf00_0000, 0, 0],
            0,
            Expect::Host,
        ),
        ("floor(-0.0)", REAL_FLOOR, [NEG_ZERO, 0, 0], 0, Expect::Host),
        (
            "floor(2^23 + 1)",
            REAL_FLOOR,
            [0x4b00_0001, 0, 0],
            0,
            Expect::Host,
        ),
        ("max(-0, +0)", REAL_MAX, [NEG_ZERO, 0, 0], 0, Expect::Host),
        ("max(+0, -0)", REAL_MAX, [0, NEG_ZERO, 0], 0, Expect::Host),
        // `f32::min` is `llvm.minnum`: a call of compiler-builtins' `fminf`
        // on the M4F, which returns the second operand on a tie, and `minss`
        // on x86_64, which keeps the first. Only the sign of a zero differs.
        (
            "min(-0, +0): the second operand",
            REAL_MIN,
            [NEG_ZERO, 0, 0],
            0,
            Expect::Arm(0),
        ),
        (
            "min(+0, -0): the second operand",
            REAL_MIN,
            [0, NEG_ZERO, 0],
            0,
            Expect::Arm(NEG_ZERO),
        ),
        ("max(NaN, 1)", REAL_MAX, [QNAN, ONE, 0], 0, Expect::Host),
        ("sin(3.0)", SIN, [0x4040_0000, 0, 0], 0, Expect::Host),
        ("cos(-3.1415927)", COS, [0xc049_0fdb, 0, 0], 0, Expect::Host),
        ("sin(0.1)", SIN, [0x3dcc_cccd, 0, 0], 0, Expect::Host),
        (
            "wrap_angle(-7.0)",
            WRAP_ANGLE,
            [0xc0e0_0000, 0, 0],
            0,
            Expect::Host,
        ),
    ]
};

#[test]
fn floating_point_matches_the_host_except_default_nan_and_min_of_zeros() {
    let Some(pil) = Pil::get() else { return };
    let mut requests: Vec<Request> = FP_PROBES
        .iter()
        .map(|&(_, op, [a, b, c], fpscr, _)| Request::FpProbe {
            op,
            a: f32::from_bits(a),
            b: f32::from_bits(b),
            c: f32::from_bits(c),
            fpscr,
        })
        .collect();
    requests.push(Request::End);
    let image = pil.run(&requests).unwrap_or_else(|e| panic!("{e}"));
    let mut host = hil_tests::pil::protocol::Machine::new(hil_tests::pil::protocol::HostBench);
    let mut wrong = Vec::new();
    for ((name, _, _, _, expect), (req, got)) in FP_PROBES.iter().zip(requests.iter().zip(&image)) {
        let on_host = host.handle(req)[1];
        let want = match expect {
            Expect::Host => on_host,
            Expect::Arm(bits) => *bits,
        };
        let note = if on_host == got[1] {
            ""
        } else {
            "  (host differs)"
        };
        println!(
            "{name:<55} image {:#010x} host {on_host:#010x}{note}",
            got[1]
        );
        if got[1] != want {
            wrong.push(format!(
                "{name}: image {:#010x}, expected {want:#010x} ({expect:?})",
                got[1]
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn hot_path_reaches_no_soft_float_panic_or_fused_routine() {
    let Some(pil) = Pil::get() else { return };
    let checker = hil_tests::pil::workspace_root().join("firmware/link-check/check-softfloat.py");
    let out = std::process::Command::new("python3")
        .arg(&checker)
        .arg(pil.image())
        .arg("tick_into")
        .output();
    let out = match out {
        Ok(out) if out.status.code().is_some_and(|c| c <= 1) => out,
        other => {
            // No python3, or no objdump: the checker could not run.
            let why = match &other {
                Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
                Err(e) => e.to_string(),
            };
            assert!(
                std::env::var_os("CI").is_none(),
                "soft-float check could not run: {why}"
            );
            eprintln!("soft-float check skipped: {why}");
            return;
        }
    };
    let report = String::from_utf8_lossy(&out.stdout);
    println!("{report}");
    assert!(
        out.status.success(),
        "the tick reaches a soft-float, panic or fused routine:\n{report}"
    );
}

/// The calls a control application makes besides `tick`, timed on the
/// image (exact instructions, `REPEATS` copies each): the rows of
/// `docs/embedding.md`'s cost table.
#[test]
fn api_calls_are_timed_and_bounded() {
    use hil_tests::pil::protocol::{call, NO_TIMING};
    let Some(pil) = Pil::get() else { return };
    // The cost rows' converters, without their events, after 400 ticks.
    let columns: [(&str, &str, &[&str]); 4] = [
        ("Table II 5 kW, IMC", "pil/cost-table-ii-5kw", &[]),
        (
            "Table II 5 kW, conv.",
            "pil/cost-table-ii-5kw",
            CONVENTIONAL,
        ),
        ("Table I, IMC", "pil/cost-table-i", &[]),
        ("user's, IMC", "pil/cost-user", &[]),
    ];
    let scenarios: Vec<Scenario> = columns
        .iter()
        .map(|&(_, file, sets)| {
            let mut s = load(file, sets);
            s.events.clear();
            let ticks = 400.0 * s.ts_s();
            s.with_duration(ticks)
                .unwrap_or_else(|e| panic!("{file}: {e}"))
        })
        .collect();
    // (label, call, a, b): `enable` and `start` are timed on a disabled
    // controller (on a running one they do nothing), after a `DISABLE`; the
    // two supervisor ticks on copies `prepare_call` puts in that state.
    let calls: [(&str, u32, f32, f32); 11] = [
        (
            "set_power_references(0.4, 0.05)",
            call::SET_POWER_REFERENCES,
            0.4,
            0.05,
        ),
        (
            "set_power_references(3, 0): refused",
            call::SET_POWER_REFERENCES,
            3.0,
            0.0,
        ),
        (
            "set_feedforward(low-pass 1.5 kHz)",
            call::SET_FEEDFORWARD,
            1500.0,
            0.0,
        ),
        ("set_feedforward(off)", call::SET_FEEDFORWARD, 0.0, 0.0),
        (
            "set_feedforward(unfiltered)",
            call::SET_FEEDFORWARD,
            f32::INFINITY,
            0.0,
        ),
        ("set_angle(1.0)", call::SET_ANGLE, 1.0, 0.0),
        ("reset()", call::RESET, 0.0, 0.0),
        ("enable() (from disabled)", call::ENABLE, 0.0, 0.0),
        ("start() (from disabled)", call::START, 0.0, 0.0),
        (
            "tick() while synchronising",
            call::TICK_SYNCHRONISING,
            0.3,
            0.0,
        ),
        ("tick() while waiting", call::TICK_WAITING, 0.3, 0.0),
    ];
    // The supervisor ticks are timed in the state they name.
    for s in &scenarios {
        let p = Params::<f32>::from_f64(&s.converter);
        let mut c = gfm_firmware::Controller::new(&p).expect("valid");
        let m = hil_tests::pil::protocol::prepare_call(&mut c, call::TICK_SYNCHRONISING, 0.3, 0.0);
        assert_eq!(c.tick(&m).status, Status::Synchronising);
        let mut c = gfm_firmware::Controller::new(&p).expect("valid");
        let m = hil_tests::pil::protocol::prepare_call(&mut c, call::TICK_WAITING, 0.3, 0.0);
        assert!(matches!(c.tick(&m).status, Status::Waiting(_)));
    }
    let recordings: Vec<Recording> = scenarios
        .iter()
        .map(|s| {
            let mut rec = record(s, &[(396, Request::Timing { repeats: REPEATS })]);
            let end = rec.requests.pop().expect("END");
            rec.expected.pop();
            let mut m = Machine::new(HostBench);
            for r in &rec.requests {
                m.handle(r);
            }
            let calibration = CALIBRATION_LOOPS.map(|n| Request::Calibrate { n });
            rec.requests.splice(0..0, calibration);
            rec.expected.splice(0..0, calibration.map(|_| [0; 8]));
            for (label, c, a, b) in calls {
                if c == call::ENABLE || c == call::START {
                    rec.requests.push(Request::Disable);
                    rec.expected.push(m.handle(&Request::Disable));
                }
                let r = Request::TimeCall { call: c, a, b };
                assert!(!label.is_empty());
                rec.expected.push(m.handle(&r));
                rec.requests.push(r);
            }
            rec.expected.push(m.handle(&end));
            rec.requests.push(end);
            rec
        })
        .collect();
    let actual = run_all(pil, &recordings);
    let mut table = vec![[String::new(), String::new(), String::new(), String::new()]; calls.len()];
    let mut cost = vec![[0u32; 4]; calls.len()];
    for (col, (rec, act)) in recordings.iter().zip(&actual).enumerate() {
        // Everything after the calibration is the host's, bit for bit.
        let replay = Recording {
            requests: rec.requests[2..].to_vec(),
            expected: rec.expected[2..].to_vec(),
        };
        if let Some(m) = first_mismatch(&replay, &act[2..]) {
            panic!("{}: the image differs from the host at {m}", columns[col].0);
        }
        let k = Timing::instructions_per_count(&act[0], &act[1]);
        assert!((k - 40.0).abs() < 1e-3, "calibration: {k}");
        let timing_reply = rec
            .requests
            .iter()
            .zip(act)
            .rev()
            .find(|(r, _)| matches!(r, Request::Timing { .. }))
            .map(|(_, a)| *a)
            .expect("a TIMING request");
        let timing = Timing {
            instructions_per_count: k,
            repeats: timing_reply[1],
            empty_counts: timing_reply[2],
        };
        let timed: Vec<u32> = rec
            .requests
            .iter()
            .zip(act)
            .filter(|(r, _)| matches!(r, Request::TimeCall { .. }))
            .map(|(_, a)| {
                assert_eq!(a[0], op::TIME_CALL);
                assert_ne!(a[2], NO_TIMING);
                timing.instructions(a[2]).expect("timed")
            })
            .collect();
        assert_eq!(timed.len(), calls.len());
        for (row, n) in timed.iter().enumerate() {
            cost[row][col] = *n;
            table[row][col] = n.to_string();
        }
    }
    let mut text = String::from("| call |");
    for (name, ..) in &columns {
        text += &format!(" {name} |");
    }
    text += "\n|---|---:|---:|---:|---:|\n";
    for ((label, ..), row) in calls.iter().zip(&table) {
        text += &format!("| `{label}` | {} |\n", row.join(" | "));
    }
    println!("instructions per call (exact, {REPEATS} repeats):\n\n{text}");
    let _ = std::fs::write(hil_tests::pil::target_dir().join("api-cost.md"), &text);
    // set_feedforward recomputes the IMC VA's coefficients (they depend on
    // f_ff); the conventional VA's do not change, but are rebuilt too.
    let ff = calls
        .iter()
        .position(|c| c.0.starts_with("set_feedforward(low"))
        .expect("row");
    assert!(
        cost[ff][0] > cost[ff][1],
        "IMC retune costs more: {:?}",
        cost[ff]
    );
    // Every call is bounded: no loops over data, no allocation.
    for (row, (label, ..)) in cost.iter().zip(&calls) {
        assert!(
            row.iter().all(|&n| n > 0 && n < 4000),
            "{label}: {row:?} instructions"
        );
    }
}
