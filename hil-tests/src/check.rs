//! A measured number against its bound, the result of one row, the printed
//! report and the failure message.
//!
//! Every row of every table (`claims`, `events`, the bad-input tables)
//! reduces to a list of [`Check`]s: a named quantity, the number measured,
//! the [`Bound`] it must satisfy and its unit. A [`RowResult`] holds them
//! with the numbers that are reported but not asserted (`notes`). The
//! report is one line per check; a failure names the row, its paper
//! reference, the quantity and by how much it missed.

use std::fmt;
use std::time::Duration;

/// What a measured number must satisfy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bound {
    /// `measured < x`.
    Below(f64),
    /// `measured > x`.
    Above(f64),
    /// `measured <= x`.
    AtMost(f64),
    /// `measured >= x`.
    AtLeast(f64),
    /// `lo <= measured <= hi`.
    Within(f64, f64),
    /// `measured == x` (counts, flags).
    Equal(f64),
}

impl Bound {
    /// Whether `measured` satisfies the bound (NaN never does).
    pub fn holds(self, measured: f64) -> bool {
        match self {
            Bound::Below(x) => measured < x,
            Bound::Above(x) => measured > x,
            Bound::AtMost(x) => measured <= x,
            Bound::AtLeast(x) => measured >= x,
            Bound::Within(lo, hi) => measured >= lo && measured <= hi,
            Bound::Equal(x) => measured == x,
        }
    }

    /// How far `measured` lies outside the bound, in its unit (0 when it
    /// holds, infinite for NaN).
    pub fn miss(self, measured: f64) -> f64 {
        if measured.is_nan() {
            return f64::INFINITY;
        }
        if self.holds(measured) {
            return 0.0;
        }
        match self {
            Bound::Below(x) | Bound::AtMost(x) => measured - x,
            Bound::Above(x) | Bound::AtLeast(x) => x - measured,
            Bound::Within(lo, hi) => {
                if measured < lo {
                    lo - measured
                } else {
                    measured - hi
                }
            }
            Bound::Equal(x) => (measured - x).abs(),
        }
    }
}

impl fmt::Display for Bound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Bound::Below(x) => write!(f, "< {}", num(x)),
            Bound::Above(x) => write!(f, "> {}", num(x)),
            Bound::AtMost(x) => write!(f, "<= {}", num(x)),
            Bound::AtLeast(x) => write!(f, ">= {}", num(x)),
            Bound::Within(lo, hi) => write!(f, "in [{}, {}]", num(lo), num(hi)),
            Bound::Equal(x) => write!(f, "= {}", num(x)),
        }
    }
}

/// A number for a report: plain for ordinary magnitudes, scientific for
/// very small or very large ones.
pub fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        format!("{x}")
    } else if x.fract() == 0.0 && x.abs() < 1e6 {
        format!("{x:.0}")
    } else if x.abs() >= 1e5 || x.abs() < 1e-3 {
        format!("{x:.3e}")
    } else {
        format!("{x:.4}")
    }
}

/// One asserted quantity.
#[derive(Clone, Debug, PartialEq)]
pub struct Check {
    /// What was measured (`growth rate after the step`, `peak |i_abc|`).
    pub quantity: String,
    /// The number.
    pub measured: f64,
    /// What it must satisfy.
    pub bound: Bound,
    /// Its unit (`1/s`, `pu`, `Hz`, `` for counts).
    pub unit: &'static str,
}

impl Check {
    /// A check of `measured` against `bound`.
    pub fn new(
        quantity: impl Into<String>,
        measured: f64,
        bound: Bound,
        unit: &'static str,
    ) -> Self {
        Self {
            quantity: quantity.into(),
            measured,
            bound,
            unit,
        }
    }

    /// Whether the bound holds.
    pub fn passed(&self) -> bool {
        self.bound.holds(self.measured)
    }
}

/// The outcome of one row.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RowResult {
    /// The row's name.
    pub row: String,
    /// Where it comes from: the paper's figure or section, or the scenario
    /// file.
    pub reference: String,
    /// The asserted quantities.
    pub checks: Vec<Check>,
    /// Numbers reported but not asserted (diagnostics, context).
    pub notes: Vec<String>,
    /// The row could not be run (a scenario that does not load, an
    /// analysis error): a failure.
    pub error: Option<String>,
    /// Wall time of the row.
    pub wall: Duration,
}

impl RowResult {
    /// An empty result for `row` from `reference`.
    pub fn new(row: impl Into<String>, reference: impl Into<String>) -> Self {
        Self {
            row: row.into(),
            reference: reference.into(),
            ..Self::default()
        }
    }

    /// Adds a check.
    pub fn check(
        &mut self,
        quantity: impl Into<String>,
        measured: f64,
        bound: Bound,
        unit: &'static str,
    ) {
        self.checks
            .push(Check::new(quantity, measured, bound, unit));
    }

    /// Adds a note.
    pub fn note(&mut self, note: impl Into<String>) {
        self.notes.push(note.into());
    }

    /// Passed: ran, and every check holds.
    pub fn passed(&self) -> bool {
        self.error.is_none() && self.checks.iter().all(Check::passed)
    }

    /// Failed: could not run, or a check missed.
    pub fn failed(&self) -> bool {
        !self.passed()
    }

    /// One line per way the row failed: the row, its reference, the
    /// quantity, the number, the bound and by how much it missed.
    pub fn failure_lines(&self) -> Vec<String> {
        let head = format!("`{}` ({})", self.row, self.reference);
        let mut lines = Vec::new();
        if let Some(e) = &self.error {
            lines.push(format!("{head}: could not run: {e}"));
        }
        for c in self.checks.iter().filter(|c| !c.passed()) {
            lines.push(format!(
                "{head}: {} = {} {}, needs {} {}: missed by {} {}",
                c.quantity,
                num(c.measured),
                c.unit,
                c.bound,
                c.unit,
                num(c.bound.miss(c.measured)),
                c.unit
            ));
        }
        lines
    }
}

/// The report of a table: per row its status and wall time, per check the
/// measured number, the bound and pass/FAIL, then the notes.
pub fn report(title: &str, rows: &[RowResult]) -> String {
    use fmt::Write as _;
    let mut s = String::new();
    let (mut pass, mut fail) = (0, 0);
    let _ = writeln!(s, "\n== {title}");
    for r in rows {
        let status = if r.passed() {
            pass += 1;
            "pass"
        } else {
            fail += 1;
            "FAIL"
        };
        let _ = writeln!(
            s,
            "[{status}] {} ({}) {:.2} s",
            r.row,
            r.reference,
            r.wall.as_secs_f64()
        );
        if let Some(e) = &r.error {
            let _ = writeln!(s, "       error: {e}");
        }
        for c in &r.checks {
            let _ = writeln!(
                s,
                "       {:<4} {:<58} {:>12} {:<4} {}",
                if c.passed() { "ok" } else { "FAIL" },
                c.quantity,
                num(c.measured),
                c.unit,
                c.bound
            );
        }
        for n in &r.notes {
            let _ = writeln!(s, "       .    {n}");
        }
    }
    let _ = writeln!(s, "== {title}: {pass} passed, {fail} failed");
    s
}

/// Prints the report and panics, naming every failed check, unless all
/// rows passed.
pub fn assert_all_passed(title: &str, rows: &[RowResult]) {
    println!("{}", report(title, rows));
    let failures: Vec<String> = rows.iter().flat_map(RowResult::failure_lines).collect();
    assert!(
        failures.is_empty(),
        "{title}: {} failure(s):\n  {}",
        failures.len(),
        failures.join("\n  ")
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_hold_and_miss_by_the_distance_outside() {
        assert!(Bound::Below(0.0).holds(-1.0) && !Bound::Below(0.0).holds(0.0));
        assert_eq!(Bound::Above(0.0).miss(-3.0), 3.0);
        assert_eq!(Bound::Within(100.0, 125.0).miss(130.0), 5.0);
        assert_eq!(Bound::Within(100.0, 125.0).miss(90.0), 10.0);
        assert_eq!(Bound::AtMost(0.05).miss(0.01), 0.0);
        assert!(!Bound::AtMost(1.0).holds(f64::NAN));
        assert_eq!(Bound::Equal(0.0).miss(f64::NAN), f64::INFINITY);
    }

    #[test]
    fn a_failure_names_the_row_the_quantity_and_the_miss() {
        let mut r = RowResult::new("conventional step", "Fig. destab_ap1");
        r.check("growth rate after the step", -2.5, Bound::Above(0.0), "1/s");
        r.check(
            "dominant frequency",
            110.0,
            Bound::Within(100.0, 125.0),
            "Hz",
        );
        assert!(r.failed() && !r.passed());
        let lines = r.failure_lines();
        assert_eq!(lines.len(), 1);
        assert_eq!(
            lines[0],
            "`conventional step` (Fig. destab_ap1): growth rate after the step = -2.5000 1/s, \
             needs > 0 1/s: missed by 2.5000 1/s"
        );
    }

    #[test]
    fn a_row_that_could_not_run_fails_with_its_error() {
        let mut r = RowResult::new("x", "y");
        r.error = Some("no such scenario".into());
        assert!(r.failed() && !r.passed());
        assert_eq!(
            r.failure_lines(),
            ["`x` (y): could not run: no such scenario"]
        );
    }
}
