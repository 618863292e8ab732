//! Sweeps: the spec's cases, the verdicts they give on the paper's f_ff
//! sweep, and shards merged back into the unsharded table.

use plant_sim::columnar::{merge_parquet, read_table, write_table};
use plant_sim::sweep::map::stability_map;
use plant_sim::sweep::{merge_csv, run_cases, Cell, Shard, Spec, SweepError, Table, TableError};
use std::path::{Path, PathBuf};

fn spec_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../params/sweeps/{name}.toml"))
}

fn csv(t: &plant_sim::sweep::Table) -> String {
    let mut buf = Vec::new();
    t.write_csv(&mut buf).unwrap();
    String::from_utf8(buf).unwrap()
}

#[test]
fn four_shards_merged_are_byte_for_byte_the_unsharded_table() {
    let spec = Spec::load(&spec_path("ff-25")).unwrap();
    assert_eq!(spec.len(), 50);
    let whole = csv(&run_cases(&spec, &spec.cases(None), || {}));
    let mut parts = Vec::new();
    let mut seen = Vec::new();
    for k in 1..=4 {
        let cases = spec.cases(Some(Shard { k, n: 4 }));
        seen.extend(cases.iter().copied());
        parts.push((format!("shard {k}"), csv(&run_cases(&spec, &cases, || {}))));
    }
    seen.sort_unstable();
    assert_eq!(
        seen,
        (0..50).collect::<Vec<_>>(),
        "shards must partition the cases"
    );
    // Any order of the shards gives the same table.
    parts.reverse();
    assert_eq!(merge_csv(&parts, Some(50)).unwrap(), whole);
    // The same in Parquet: the shards' tables merged read back as the
    // unsharded one.
    let dir = std::env::temp_dir().join(format!("plant-sim-sweep-pq-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let whole_pq = dir.join("whole.parquet");
    write_table(&run_cases(&spec, &spec.cases(None), || {}), &whole_pq).unwrap();
    let shards: Vec<PathBuf> = (1..=4)
        .map(|k| {
            let p = dir.join(format!("shard-{k}.parquet"));
            let cases = spec.cases(Some(Shard { k, n: 4 }));
            write_table(&run_cases(&spec, &cases, || {}), &p).unwrap();
            p
        })
        .collect();
    let merged_pq = dir.join("merged.parquet");
    merge_parquet(&shards, &merged_pq).unwrap();
    let (a, b) = (
        read_table(&whole_pq).unwrap(),
        read_table(&merged_pq).unwrap(),
    );
    assert_eq!(a.rows.len(), 50);
    assert_eq!(a, b);
    let _ = std::fs::remove_dir_all(&dir);
    // A missing shard or a duplicated one is refused.
    assert!(matches!(
        merge_csv(&parts[..3], Some(50)),
        Err(SweepError::CaseMissing { .. })
    ));
    let mut twice = parts.clone();
    twice.push(parts[0].clone());
    assert!(matches!(
        merge_csv(&twice, None),
        Err(SweepError::CaseTwice { .. })
    ));
}

#[test]
fn shards_merged_and_read_back_draw_the_map_of_the_unsharded_sweep() {
    let dir = std::env::temp_dir().join(format!("plant-sim-sweep-map-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/scenarios/sim-conv-ff50.toml");
    let path = dir.join("map.toml");
    std::fs::write(
        &path,
        format!(
            "base = {:?}\n[[axes]]\nkey = \"converter.f_ff_hz\"\nlog = {{ from = 50.0, to = 1900.0, n = 4 }}\n\
             [[axes]]\nkey = \"grid.scr\"\nvalues = [8.0, 18.0, 26.0]\n",
            base.display().to_string()
        ),
    )
    .unwrap();
    let spec = Spec::load(&path).unwrap();
    let m = spec
        .map
        .as_ref()
        .expect("a two-axis numeric sweep has a map");
    let whole = run_cases(&spec, &spec.cases(None), || {});
    let parts: Vec<(String, String)> = (1..=3)
        .map(|k| {
            let cases = spec.cases(Some(Shard { k, n: 3 }));
            (format!("shard {k}"), csv(&run_cases(&spec, &cases, || {})))
        })
        .collect();
    let merged = merge_csv(&parts, Some(spec.len())).unwrap();
    let back = Table::from_csv(&merged, spec.columns()).unwrap();
    assert_eq!(back, whole);
    let map = stability_map(&spec, m, &back).unwrap();
    assert_eq!(Some(map.clone()), stability_map(&spec, m, &whole));
    // A boundary is on it: the conventional design loses stability at high
    // f_ff (Section III) and keeps it at 50 Hz.
    let verdicts: Vec<bool> = map.panels[0]
        .cells
        .iter()
        .flatten()
        .filter_map(|c| c.map(|c| c.1))
        .collect();
    assert_eq!(verdicts.len(), 12);
    assert!(
        verdicts.contains(&true) && verdicts.contains(&false),
        "{verdicts:?}"
    );
    // A CSV of another spec is refused, naming the header.
    let other = Table::from_csv("case,x\n0,1\n", spec.columns()).unwrap_err();
    assert!(
        matches!(&other, TableError::Header { header, .. } if header == "case,x"),
        "{other}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_papers_f_ff_sweep_loses_the_conventional_design_and_keeps_the_imc_one() {
    // Fig. sweep and the claim of Section III: on the SCR-18 grid with C_g,
    // the conventional VA turns unstable at high f_ff, the IMC VA does not.
    let spec = Spec::load(&spec_path("ff-25")).unwrap();
    let t = run_cases(&spec, &spec.cases(None), || {});
    let col = |n: &str| t.column(n).unwrap();
    let (va, ff, st, err) = (
        col("converter.va"),
        col("converter.f_ff_hz"),
        col("eigen_stable"),
        col("error"),
    );
    let mut conventional_unstable_above = f64::INFINITY;
    for r in &t.rows {
        let Cell::Float(f) = r[ff] else {
            panic!("{r:?}")
        };
        if f >= 2000.0 {
            // f_s / 2: the firmware refuses it, and the row says why.
            assert!(
                matches!(&r[err], Cell::Text(e) if e.contains("f_ff")),
                "{r:?}"
            );
            continue;
        }
        assert_eq!(r[err], Cell::Null, "{r:?}");
        match (&r[va], &r[st]) {
            (Cell::Text(v), Cell::Bool(false)) if v == "conventional" => {
                conventional_unstable_above = conventional_unstable_above.min(f)
            }
            (Cell::Text(v), Cell::Bool(s)) if v == "imc" => assert!(*s, "{r:?}"),
            _ => {}
        }
    }
    assert!(
        conventional_unstable_above > 500.0 && conventional_unstable_above < 1500.0,
        "conventional unstable from {conventional_unstable_above} Hz"
    );
}

#[test]
fn bad_specs_are_refused_naming_the_problem() {
    let dir = std::env::temp_dir().join(format!("plant-sim-sweep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |text: &str| {
        let p = dir.join("s.toml");
        std::fs::write(&p, text).unwrap();
        p
    };
    for (text, field, needle) in [
        // Not valid for the spec's schema: the TOML parser names the place.
        ("base = \"x.toml\"\n", "", "missing field `axes`"),
        (
            "base = \"x.toml\"\n[[axes]]\nkey = \"grid.scr\"\nvalues = [1]\nlinear = { from = 1, to = 2, n = 2 }\n",
            "axes[0]",
            "exactly one",
        ),
        (
            "base = \"x.toml\"\ncombine = \"zip\"\n[[axes]]\nkey = \"a.b\"\nvalues = [1, 2]\n[[axes]]\nkey = \"a.c\"\nvalues = [1]\n",
            "combine",
            "equal length",
        ),
        ("base = \"x.toml\"\n[[axes]]\nkey = \"grid.\"\nvalues = [1]\n", "axes[0].key", "key"),
        // Sizes that would not fit in memory are refused before anything
        // is allocated.
        (
            "base = \"x.toml\"\n[[axes]]\nkey = \"grid.scr\"\nlog = { from = 1, to = 2, n = 100000000000 }\n",
            "axes[0]",
            "cases a spec may hold",
        ),
        (
            "base = \"x.toml\"\n[[axes]]\nkey = \"grid.scr\"\nlinear = { from = 1, to = 2, n = 100000 }\n[[axes]]\nkey = \"converter.f_ff_hz\"\nlinear = { from = 1, to = 2, n = 100000 }\n[[axes]]\nkey = \"operating_point.p_r_pu\"\nlinear = { from = 0, to = 1, n = 100000 }\n",
            "axes",
            "100000 x 100000 x 100000",
        ),
        (
            "base = \"x.toml\"\nband_points = 1000000000\n[[axes]]\nkey = \"grid.scr\"\nvalues = [1]\n",
            "band_points",
            "band_points",
        ),
    ] {
        let e = Spec::load(&write(text)).unwrap_err();
        assert!(e.to_string().contains(needle), "{needle:?} not in {e}");
        let SweepError::Spec(spec) = &e else {
            panic!("not a spec error: {e}")
        };
        assert_eq!(spec.field.as_deref().unwrap_or(""), field, "{e}");
    }
    let _ = std::fs::remove_dir_all(dir);
}
