//! Files from a run: the time series as CSV and the summary as JSON. This
//! layer only writes what the engine and the analysis computed.

use crate::engine::summary::Summary;
use crate::engine::trace::Trace;
use crate::engine::Sample;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// The CSV columns, in order (the header row). dq quantities are per unit
/// in the controller frame, phase quantities in A and V.
pub const CSV_COLUMNS: [&str; 24] = [
    "t_s",
    "i_d_pu",
    "i_q_pu",
    "v_d_pu",
    "v_q_pu",
    "i_ref_d_pu",
    "i_ref_q_pu",
    "e_ref_d_pu",
    "e_ref_q_pu",
    "i_a_a",
    "i_b_a",
    "i_c_a",
    "v_a_v",
    "v_b_v",
    "v_c_v",
    "p_pu",
    "q_pu",
    "p_r_pu",
    "q_r_pu",
    "theta_rad",
    "f_hz",
    "e_pu",
    "f_ff_hz",
    "status",
];

/// The numeric columns of `s`, in [`CSV_COLUMNS`] order (all but `status`).
pub fn sample_numbers(s: &Sample) -> [f64; 23] {
    [
        s.t_s,
        s.i_dq_pu[0],
        s.i_dq_pu[1],
        s.v_dq_pu[0],
        s.v_dq_pu[1],
        s.i_ref_dq_pu[0],
        s.i_ref_dq_pu[1],
        s.e_ref_dq_pu[0],
        s.e_ref_dq_pu[1],
        s.i_abc_a[0],
        s.i_abc_a[1],
        s.i_abc_a[2],
        s.v_abc_v[0],
        s.v_abc_v[1],
        s.v_abc_v[2],
        s.p_pu,
        s.q_pu,
        s.p_r_pu,
        s.q_r_pu,
        s.theta_rad,
        s.f_hz,
        s.e_pu,
        s.f_ff_hz,
    ]
}

/// Longest CSV row \[B\]: 23 numbers of at most 24 characters (`zmij`'s
/// longest, `-1.2345678901234567e-308`), the status name, the separators.
const CSV_ROW_MAX: usize = 23 * 25 + 64;

/// Writes one CSV row of `s` (no newline handling beyond `\n`). Numbers are
/// the shortest decimal that reads back to the same `f64` (`zmij`), `inf`,
/// `-inf` or `NaN`. The row is put together in a buffer on the stack and
/// written at once.
pub fn write_csv_row(w: &mut impl Write, s: &Sample) -> io::Result<()> {
    let mut row = [0u8; CSV_ROW_MAX];
    let mut n = 0;
    let mut put = |bytes: &[u8]| {
        // Within CSV_ROW_MAX by construction; a longer status name would be
        // cut, never overrun.
        let end = (n + bytes.len()).min(CSV_ROW_MAX);
        row[n..end].copy_from_slice(&bytes[..end - n]);
        n = end;
    };
    let mut buf = zmij::Buffer::new();
    for x in sample_numbers(s) {
        put(buf.format(x).as_bytes());
        put(b",");
    }
    put(s.status.name().as_bytes());
    put(b"\n");
    w.write_all(&row[..n])
}

/// Where the samples of a run go as it runs: a CSV or a Parquet file.
pub trait SampleSink {
    /// Writes the next kept sample.
    fn write(&mut self, s: &Sample) -> io::Result<()>;
    /// Writes what is buffered and closes the file.
    fn finish(self: Box<Self>) -> io::Result<()>;
}

/// The samples as CSV with a header row, written as they come.
pub struct CsvWriter<W: Write> {
    w: W,
}

impl<W: Write> CsvWriter<W> {
    /// Writes the header row to `w`.
    pub fn new(mut w: W) -> io::Result<Self> {
        writeln!(w, "{}", CSV_COLUMNS.join(","))?;
        Ok(Self { w })
    }

    /// Writes the buffered rows and returns the writer.
    pub fn into_inner(mut self) -> io::Result<W> {
        self.w.flush()?;
        Ok(self.w)
    }
}

impl<W: Write> SampleSink for CsvWriter<W> {
    fn write(&mut self, s: &Sample) -> io::Result<()> {
        write_csv_row(&mut self.w, s)
    }

    fn finish(self: Box<Self>) -> io::Result<()> {
        self.into_inner().map(drop)
    }
}

/// A CSV file at `path` for samples.
pub fn csv_file(path: &Path) -> io::Result<CsvWriter<BufWriter<File>>> {
    CsvWriter::new(BufWriter::with_capacity(1 << 20, File::create(path)?))
}

/// Samples a [`Background`] sink hands over at a time.
const BATCH: usize = 4096;
/// Batches in flight between the run and the writer thread.
const BATCHES_IN_FLIGHT: usize = 4;

/// A sink that formats and writes on its own thread, so the run goes on
/// while its rows are written (on a second core). Samples go over in
/// batches of `BATCH`, at most `BATCHES_IN_FLIGHT` of them queued
/// (about 4 MB): a writer slower than the run holds the run back rather
/// than fill the memory. The first write error stops the writer; the run
/// sees it at the next hand-over or at [`finish`](SampleSink::finish).
pub struct Background {
    batch: Vec<Sample>,
    tx: Option<std::sync::mpsc::SyncSender<Vec<Sample>>>,
    writer: Option<std::thread::JoinHandle<io::Result<()>>>,
}

impl Background {
    /// Runs `sink` on a new thread.
    pub fn spawn(mut sink: Box<dyn SampleSink + Send>) -> io::Result<Self> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<Sample>>(BATCHES_IN_FLIGHT);
        let writer = std::thread::Builder::new()
            .name("plant-sim writer".into())
            .spawn(move || {
                for batch in rx {
                    for s in &batch {
                        sink.write(s)?;
                    }
                }
                sink.finish()
            })?;
        Ok(Self {
            batch: Vec::with_capacity(BATCH),
            tx: Some(tx),
            writer: Some(writer),
        })
    }

    /// Hands the batch over; on a writer that stopped, its error.
    fn send(&mut self) -> io::Result<()> {
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        let sent = self.tx.as_ref().is_some_and(|tx| tx.send(batch).is_ok());
        if sent {
            Ok(())
        } else {
            self.join()
        }
    }

    /// Closes the queue and waits for the writer.
    fn join(&mut self) -> io::Result<()> {
        self.tx = None;
        match self.writer.take().map(std::thread::JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(io::Error::other("the writer thread panicked")),
            None => Err(io::Error::other("the writer has stopped")),
        }
    }
}

impl SampleSink for Background {
    fn write(&mut self, s: &Sample) -> io::Result<()> {
        self.batch.push(*s);
        if self.batch.len() == BATCH {
            self.send()?;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> io::Result<()> {
        if !self.batch.is_empty() {
            self.send()?;
        }
        self.join()
    }
}

/// Writes the trace's samples to `w` as CSV with a header row.
pub fn write_csv(w: &mut impl Write, trace: &Trace) -> io::Result<()> {
    let mut csv = CsvWriter::new(w)?;
    for s in &trace.samples {
        csv.write(s)?;
    }
    csv.into_inner().map(drop)
}

/// Writes the trace's samples to the file `path` as CSV.
pub fn write_csv_file(path: &Path, trace: &Trace) -> io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    write_csv(&mut w, trace)
}

/// The summary as one line of JSON.
pub fn summary_json(summary: &Summary) -> String {
    // A struct of numbers, strings and options: serialisation cannot fail.
    serde_json::to_string(summary).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
}

/// A short human-readable table of the summary.
pub fn summary_text(summary: &Summary) -> String {
    let mut s = format!(
        "{}: {} periods of {} us ({} s), tau_d = {} us, controller in {}\n",
        summary.scenario,
        summary.ticks,
        short(summary.ts_s * 1e6),
        short(summary.duration_s),
        short(summary.tau_d_s * 1e6),
        summary.controller_float
    );
    s.push_str(&warnings_text(&summary.warnings));
    s.push_str(
        "  segment [s]          verdict    f_dq [Hz]  growth [1/s]  amplitude [pu]  event\n",
    );
    for seg in &summary.segments {
        let verdict = match seg.stable {
            Some(true) => "stable",
            Some(false) if seg.saturated => "limit-cyc",
            Some(false) if seg.tripped => "tripped",
            Some(false) => "UNSTABLE",
            None => "n/a",
        };
        let (f, g) = if seg.detected {
            (
                format!("{:9.2}", seg.dominant_hz.unwrap_or(0.0)),
                format!("{:12.3}", seg.growth_per_s.unwrap_or(0.0)),
            )
        } else {
            (format!("{:>9}", "-"), format!("{:>12}", "none"))
        };
        s.push_str(&format!(
            "  {:7.3} .. {:7.3}  {:9}  {}  {}  {:14.3e}  {}\n",
            seg.t_start_s,
            seg.t_end_s,
            verdict,
            f,
            g,
            seg.max_amplitude_pu.unwrap_or(0.0),
            seg.event.as_deref().unwrap_or("(start)")
        ));
    }
    if let Some(fault) = &summary.fault {
        s.push_str(&format!("  tripped at {} s: {}\n", fault.t_s, fault.kind));
    }
    let f = &summary.final_;
    s.push_str(&format!(
        "  final (mean of the last 0.1 s): P = {:.4} pu (P_r = {}), Q = {:.4} pu (Q_r = {})\n",
        f.p_pu, f.p_r_pu, f.q_pu, f.q_r_pu
    ));
    s
}

/// The warnings as a block framed so that no one misses it (empty when
/// there are none).
pub fn warnings_text(warnings: &[crate::engine::summary::Warning]) -> String {
    if warnings.is_empty() {
        return String::new();
    }
    let rule = "!".repeat(78);
    let mut s = format!(
        "{rule}\n!! {} WARNING{}: the result is not what the scenario asked for\n",
        warnings.len(),
        if warnings.len() == 1 { "" } else { "S" }
    );
    for w in warnings {
        s.push_str(&format!(
            "!! [{}] at {} s:\n!!     {}\n",
            w.kind,
            short(w.t_s),
            w.message
        ));
    }
    s.push_str(&rule);
    s.push('\n');
    s
}

/// A number with at most six decimals and no trailing zeros.
fn short(x: f64) -> String {
    let s = format!("{x:.6}");
    s.trim_end_matches('0').trim_end_matches('.').to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::StatusCode;

    #[test]
    fn csv_rows_have_as_many_fields_as_the_header() {
        let s = Sample {
            t_s: 0.5,
            f_ff_hz: f64::INFINITY,
            status: StatusCode::LimitingCurrent,
            ..Sample::default()
        };
        let mut buf = Vec::new();
        write_csv_row(&mut buf, &s).unwrap();
        let row = String::from_utf8(buf).unwrap();
        assert_eq!(row.trim_end().split(',').count(), CSV_COLUMNS.len());
        assert!(row.starts_with("0.5,"));
        assert!(row.trim_end().ends_with(",inf,limiting_current"), "{row}");
    }
}
