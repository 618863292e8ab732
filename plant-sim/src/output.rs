//! Files from a run: the time series as CSV and the summary as JSON. This
//! layer only writes what the engine and the analysis computed.

use crate::engine::summary::Summary;
use crate::engine::trace::Trace;
use crate::engine::Sample;
use std::fs::File;
use std::io::{self, Write};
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

/// Bytes of rows [`CsvWriter`] collects before it writes them at once.
const CSV_FLUSH_BYTES: usize = 1 << 20;

/// Formats samples as CSV rows into one growing byte buffer. Numbers are
/// the shortest decimal that reads back to the same `f64` (`zmij`), `inf`,
/// `-inf` or `NaN`. A number with the same bits as the one above it in the
/// previous row of the buffer is copied from that row's text rather than
/// formatted again (a constant reference, the feedforward cut-off, a
/// held controller output): the same bits give the same text, so the
/// bytes are those of formatting every number.
#[derive(Debug, Default)]
pub struct CsvRows {
    /// Zero-filled room; the rows are `bytes[..end]`.
    bytes: Vec<u8>,
    end: usize,
    /// Whether `bytes` ends with a row, whose numbers' bits are `bits` and
    /// their texts `bytes[spans[i].0..spans[i].1]`.
    previous: bool,
    bits: [u64; 23],
    spans: [(usize, usize); 23],
}

impl CsvRows {
    /// An empty buffer with room for `capacity` bytes.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            bytes: vec![0; capacity],
            ..Self::default()
        }
    }

    /// Appends the row of `s`, ended by `\n`.
    pub fn push(&mut self, s: &Sample) {
        if self.bytes.len() < self.end + CSV_ROW_MAX {
            let room = (2 * self.bytes.len()).max(self.end + CSV_ROW_MAX);
            self.bytes.resize(room, 0);
        }
        let mut n = self.end;
        let mut buf = zmij::Buffer::new();
        for (i, x) in sample_numbers(s).into_iter().enumerate() {
            let bits = x.to_bits();
            let (done, rest) = self.bytes.split_at_mut(n);
            let len = if self.previous && self.bits[i] == bits {
                let (a, b) = self.spans[i];
                put(rest, &done[a..b])
            } else {
                self.bits[i] = bits;
                put(rest, buf.format(x).as_bytes())
            };
            self.spans[i] = (n, n + len);
            n += len;
            n += put(&mut self.bytes[n..], b",");
        }
        n += put(&mut self.bytes[n..], s.status.name().as_bytes());
        n += put(&mut self.bytes[n..], b"\n");
        self.end = n;
        self.previous = true;
    }

    /// The rows so far.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.end]
    }

    /// Bytes of the rows so far.
    pub fn len(&self) -> usize {
        self.end
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.end == 0
    }

    /// Drops the rows, keeping the buffer's memory.
    pub fn clear(&mut self) {
        self.end = 0;
        self.previous = false;
    }
}

/// Copies `src` to the start of `dst` and returns its length. A field of a
/// row is a few to 24 bytes: up to 32 they are moved as two fixed-size,
/// possibly overlapping, pieces (no call to `memcpy`, whose call costs more
/// than the move at these lengths).
#[inline(always)]
fn put(dst: &mut [u8], src: &[u8]) -> usize {
    let n = src.len();
    let mut two = |k: usize| {
        dst[..k].copy_from_slice(&src[..k]);
        dst[n - k..n].copy_from_slice(&src[n - k..]);
    };
    match n {
        16..=32 => two(16),
        8..=15 => two(8),
        4..=7 => two(4),
        0..=3 => dst.iter_mut().zip(src).for_each(|(d, s)| *d = *s),
        _ => dst[..n].copy_from_slice(src),
    }
    n
}

/// Writes the header row: the [`CSV_COLUMNS`].
fn write_csv_header(w: &mut impl Write) -> io::Result<()> {
    writeln!(w, "{}", CSV_COLUMNS.join(","))
}

/// Writes one CSV row of `s` (as [`CsvRows`] formats it).
pub fn write_csv_row(w: &mut impl Write, s: &Sample) -> io::Result<()> {
    let mut row = CsvRows::with_capacity(CSV_ROW_MAX);
    row.push(s);
    w.write_all(row.as_bytes())
}

/// Where the samples of a run go as it runs: a CSV or a Parquet file.
pub trait SampleSink {
    /// Writes the next kept sample.
    fn write(&mut self, s: &Sample) -> io::Result<()>;
    /// Writes what is buffered and closes the file.
    fn finish(self: Box<Self>) -> io::Result<()>;
}

/// The samples as CSV with a header row. Rows are formatted into a buffer
/// of about 1 MiB and written to `w` a buffer at a time, so
/// `w` needs no buffering of its own.
pub struct CsvWriter<W: Write> {
    w: W,
    rows: CsvRows,
}

impl<W: Write> CsvWriter<W> {
    /// Writes the header row to `w`.
    pub fn new(mut w: W) -> io::Result<Self> {
        write_csv_header(&mut w)?;
        Ok(Self {
            w,
            rows: CsvRows::with_capacity(CSV_FLUSH_BYTES + CSV_ROW_MAX),
        })
    }

    /// Writes the buffered rows and returns the writer.
    pub fn into_inner(mut self) -> io::Result<W> {
        self.w.write_all(self.rows.as_bytes())?;
        self.w.flush()?;
        Ok(self.w)
    }
}

impl<W: Write> SampleSink for CsvWriter<W> {
    fn write(&mut self, s: &Sample) -> io::Result<()> {
        self.rows.push(s);
        if self.rows.len() >= CSV_FLUSH_BYTES {
            self.w.write_all(self.rows.as_bytes())?;
            self.rows.clear();
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> io::Result<()> {
        self.into_inner().map(drop)
    }
}

/// Samples a [`Background`] sink hands over at a time.
const BATCH: usize = 1024;
/// Batches queued for each thread a [`Background`] sink hands them to.
const QUEUED: usize = 2;
/// Most threads formatting CSV rows at once ([`Background::csv`]).
const MAX_FORMATTERS: usize = 3;

type Batch = Vec<Sample>;
type Worker = std::thread::JoinHandle<io::Result<()>>;

/// A sink that formats and writes on threads of its own, so the run goes
/// on while its rows are written (on the other cores). Samples go over in
/// batches of `BATCH`, at most `QUEUED` of them queued for each thread
/// (a few MB in all): a writer slower than the run holds the run back
/// rather than fill the memory. The first write error stops the writer;
/// the run sees it at the next hand-over or at
/// [`finish`](SampleSink::finish).
pub struct Background {
    batch: Batch,
    /// The queues the batches are dealt to, in turn.
    queues: Vec<std::sync::mpsc::SyncSender<Batch>>,
    next: usize,
    /// The CSV formatters ([`Background::csv`]); none for [`Background::spawn`].
    formatters: Vec<Worker>,
    writer: Option<Worker>,
}

impl Background {
    /// Runs `sink` on a new thread.
    pub fn spawn(mut sink: Box<dyn SampleSink + Send>) -> io::Result<Self> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Batch>(QUEUED);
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
        Ok(Self::new(vec![tx], Vec::new(), writer))
    }

    /// A CSV file at `path` (the bytes of a [`CsvWriter`]), its rows
    /// formatted by one thread per core (at most `MAX_FORMATTERS`) and
    /// written by one more. Batch `k` goes to formatter `k mod n`, and the
    /// writer takes the formatted batches from the formatters in the same
    /// turn, so the rows are written in the order they came.
    pub fn csv(path: &Path) -> io::Result<Self> {
        let n = std::thread::available_parallelism()
            .map_or(1, usize::from)
            .clamp(1, MAX_FORMATTERS);
        let mut file = File::create(path)?;
        write_csv_header(&mut file)?;
        let (mut queues, mut formatters, mut formatted, mut returns) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for k in 0..n {
            let (tx, rx) = std::sync::mpsc::sync_channel::<Batch>(QUEUED);
            let (done_tx, done_rx) = std::sync::mpsc::sync_channel::<CsvRows>(QUEUED);
            let (back_tx, back_rx) = std::sync::mpsc::sync_channel::<CsvRows>(1);
            formatters.push(
                std::thread::Builder::new()
                    .name(format!("plant-sim csv {k}"))
                    .spawn(move || {
                        for batch in rx {
                            let mut rows = back_rx
                                .try_recv()
                                .unwrap_or_else(|_| CsvRows::with_capacity(BATCH * CSV_ROW_MAX));
                            rows.clear();
                            batch.iter().for_each(|s| rows.push(s));
                            if done_tx.send(rows).is_err() {
                                break;
                            }
                        }
                        Ok(())
                    })?,
            );
            queues.push(tx);
            formatted.push(done_rx);
            returns.push(back_tx);
        }
        let writer = std::thread::Builder::new()
            .name("plant-sim writer".into())
            .spawn(move || {
                // Formatter k's queue ends (empty and closed) only after
                // the last batch: the batches after it would have been
                // dealt after one of its own.
                for k in (0..n).cycle() {
                    let Ok(rows) = formatted[k].recv() else {
                        break;
                    };
                    file.write_all(rows.as_bytes())?;
                    let _ = returns[k].try_send(rows);
                }
                file.flush()
            })?;
        Ok(Self::new(queues, formatters, writer))
    }

    fn new(
        queues: Vec<std::sync::mpsc::SyncSender<Batch>>,
        formatters: Vec<Worker>,
        writer: Worker,
    ) -> Self {
        Self {
            batch: Vec::with_capacity(BATCH),
            queues,
            next: 0,
            formatters,
            writer: Some(writer),
        }
    }

    /// Hands the batch over; on a writer that stopped, its error.
    fn send(&mut self) -> io::Result<()> {
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        let sent = self
            .queues
            .get(self.next)
            .is_some_and(|tx| tx.send(batch).is_ok());
        self.next = (self.next + 1) % self.queues.len().max(1);
        if sent {
            Ok(())
        } else {
            self.join()
        }
    }

    /// Closes the queues and waits for the formatters and the writer.
    fn join(&mut self) -> io::Result<()> {
        self.queues.clear();
        let panicked = |_| io::Error::other("the writer thread panicked");
        let formatted = self
            .formatters
            .drain(..)
            .try_for_each(|f| f.join().map_err(panicked).and_then(|r| r));
        let written = match self.writer.take() {
            Some(w) => w.join().map_err(panicked).and_then(|r| r),
            None => Err(io::Error::other("the writer has stopped")),
        };
        written.and(formatted)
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
    write_csv(&mut File::create(path)?, trace)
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

    #[test]
    fn background_csv_writes_the_bytes_of_a_csv_writer_in_order() {
        // Several batches, so every formatter has some and the last is
        // partly filled; every row differs (t_s), some numbers repeat.
        let samples: Vec<Sample> = (0..(5 * BATCH + 17))
            .map(|k| Sample {
                t_s: k as f64 * 2e-5,
                i_dq_pu: [(k as f64 * 0.1).cos(), 0.25],
                e_pu: if k % 1000 < 500 { 1.0 } else { 1.0 + 1e-9 },
                status: StatusCode::Running,
                ..Sample::default()
            })
            .collect();
        let mut want = CsvWriter::new(Vec::new()).unwrap();
        samples.iter().for_each(|s| want.write(s).unwrap());
        let want = want.into_inner().unwrap();

        let path = std::env::temp_dir().join(format!(
            "plant-sim-background-csv-{}.csv",
            std::process::id()
        ));
        let mut sink = Box::new(Background::csv(&path).unwrap());
        samples.iter().for_each(|s| sink.write(s).unwrap());
        sink.finish().unwrap();
        let got = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert!(got == want, "the files differ");
    }

    /// The row of `s` with every number formatted on its own.
    fn row_formatted_alone(s: &Sample) -> String {
        let mut fields: Vec<String> = sample_numbers(s)
            .into_iter()
            .map(|x| zmij::Buffer::new().format(x).to_owned())
            .collect();
        fields.push(s.status.name().to_owned());
        fields.join(",") + "\n"
    }

    #[test]
    fn rows_copied_from_the_previous_row_equal_rows_formatted_alone() {
        // Numbers that repeat from row to row (and -0.0 beside 0.0, NaN,
        // inf) interleaved with ones that change, across a buffer clear.
        let samples: Vec<Sample> = (0..40)
            .map(|k| Sample {
                t_s: k as f64 * 0.00025,
                i_dq_pu: [(k as f64).sin(), if k % 3 == 0 { -0.0 } else { 0.0 }],
                p_r_pu: if k < 20 { 0.5 } else { 0.1 + 0.2 },
                f_hz: if k % 5 == 0 { f64::NAN } else { 50.0 },
                f_ff_hz: f64::INFINITY,
                status: if k < 30 {
                    StatusCode::Running
                } else {
                    StatusCode::LimitingCurrent
                },
                ..Sample::default()
            })
            .collect();
        let mut rows = CsvRows::default();
        let mut got = Vec::new();
        for (k, s) in samples.iter().enumerate() {
            rows.push(s);
            if k % 7 == 6 {
                got.extend_from_slice(rows.as_bytes());
                rows.clear();
            }
        }
        got.extend_from_slice(rows.as_bytes());
        let want: String = samples.iter().map(row_formatted_alone).collect();
        assert_eq!(String::from_utf8(got).unwrap(), want);
    }
}
