//! The sweep benchmark: params/sweeps/bench-eigen-1000.toml, 1000 cases,
//! eigenvalues only, on rayon's pool (one worker per core). Prints the wall
//! time of the whole sweep (the target is 10 s on 2 cores) and per case.
//!
//! `cargo bench -p plant-sim --bench sweep`

use plant_sim::sweep::{run_cases, Spec};
use std::path::Path;
use std::time::Instant;

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/sweeps/bench-eigen-1000.toml");
    let spec = Spec::load(&path).expect("the benchmark spec");
    let cases = spec.cases(None);
    let threads = rayon::current_num_threads();
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let started = Instant::now();
        let t = run_cases(&spec, &cases, || {});
        let wall = started.elapsed().as_secs_f64();
        assert_eq!(t.rows.len(), cases.len());
        best = best.min(wall);
    }
    println!(
        "sweep {}: {} cases, eigenvalues only, {threads} threads: best of 3 {best:.2} s ({:.2} ms per case)",
        spec.name,
        cases.len(),
        1e3 * best / cases.len() as f64
    );
}
