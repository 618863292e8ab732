//! The lock-step channel: the image and the host exchange records tick by
//! tick through two named pipes.
//!
//! The session directory holds `pil-in.bin` and `pil-out.bin` as FIFOs
//! (`mkfifo`) instead of files. The image opens them exactly as in a batch
//! replay (semihosting `SYS_OPEN`, `"rb"` and `"wb"`), and its `SYS_READ`
//! blocks in QEMU until the host has written; it writes its queued replies
//! before every read that could block (`pil-target`'s `Link`). The host
//! writes one tick's requests (the commands due, then the `TICK`) in one
//! `write` and reads exactly one reply per request. A timed tick's SysTick
//! reads lie within one request, never across a semihosting call, so its
//! counts are those of a batch run (a test replays a cost run both ways).
//!
//! Opening a FIFO blocks until its other end is opened: the image opens
//! `pil-in.bin` then `pil-out.bin`, the host opens them in the same order.
//! A watchdog thread bounds every wait: if QEMU exits or overruns
//! [`SESSION_TIMEOUT`], it kills QEMU and from then on keeps opening the
//! pipes' far ends without blocking, so that a host stuck in `open`
//! returns, and its next read or write fails instead of hanging.

use super::protocol::{self, Record, Request, RECORD_BYTES};
use super::{scratch_dir, session_file, Pil, PilError, SESSION_TIMEOUT};
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A running QEMU session driven request by request.
///
/// ```no_run
/// # use hil_tests::pil::{Pil, protocol::Request};
/// let pil = Pil::get().expect("QEMU and the target are installed");
/// let mut s = pil.lock_step()?;
/// let info = s.exchange(&[Request::Info])?;
/// s.exchange(&[Request::End])?;
/// s.finish()?;
/// # Ok::<(), hil_tests::PilError>(())
/// ```
pub struct LockStep {
    to_image: Option<File>,
    from_image: Option<File>,
    child: Arc<Mutex<Child>>,
    stop: Arc<AtomicBool>,
    watchdog: Option<JoinHandle<()>>,
    dir: PathBuf,
    /// Every byte sent, kept with `PIL_KEEP` (`sent.bin`: a batch input).
    sent: Option<Vec<u8>>,
    requests: usize,
}

impl Pil {
    /// Starts QEMU on the image with the lock-step channel in a fresh
    /// session directory (kept, with `sent.bin` and `qemu.log`, when
    /// `PIL_KEEP` is set).
    pub fn lock_step(&self) -> Result<LockStep, PilError> {
        let dir = scratch_dir()?;
        for name in [protocol::INPUT_FILE, protocol::OUTPUT_FILE] {
            let path = session_file(&dir, name);
            let out = Command::new("mkfifo")
                .arg(&path)
                .output()
                .map_err(|e| PilError::Spawn {
                    program: "mkfifo".into(),
                    reason: e.to_string(),
                })?;
            if !out.status.success() {
                return Err(PilError::Io {
                    path,
                    reason: format!("mkfifo: {}", String::from_utf8_lossy(&out.stderr)),
                });
            }
        }
        let child = self.spawn_qemu(&dir, &dir.join("qemu.log"))?;
        let child = Arc::new(Mutex::new(child));
        let stop = Arc::new(AtomicBool::new(false));
        let watchdog = {
            let (child, stop, dir) = (Arc::clone(&child), Arc::clone(&stop), dir.clone());
            std::thread::spawn(move || watch(&child, &stop, &dir))
        };
        let mut s = LockStep {
            to_image: None,
            from_image: None,
            child,
            stop,
            watchdog: Some(watchdog),
            sent: std::env::var_os("PIL_KEEP").map(|_| Vec::new()),
            dir,
            requests: 0,
        };
        // The image's order: its input first.
        let to_image = open_pipe(&s.dir, protocol::INPUT_FILE, true);
        s.to_image = Some(to_image.map_err(|e| s.failure(None, format!("opening: {e}")))?);
        let from_image = open_pipe(&s.dir, protocol::OUTPUT_FILE, false);
        s.from_image = Some(from_image.map_err(|e| s.failure(None, format!("opening: {e}")))?);
        Ok(s)
    }
}

/// Opens one end of a pipe of `dir` (blocking until the other end is open).
fn open_pipe(dir: &Path, name: &std::ffi::CStr, write: bool) -> std::io::Result<File> {
    OpenOptions::new()
        .read(!write)
        .write(write)
        .open(session_file(dir, name))
}

impl LockStep {
    /// Sends `requests` in one write and reads their replies, one each.
    pub fn exchange(&mut self, requests: &[Request]) -> Result<Vec<Record>, PilError> {
        let bytes: Vec<u8> = requests
            .iter()
            .flat_map(|r| protocol::record_to_bytes(&r.encode()))
            .collect();
        if let Some(sent) = &mut self.sent {
            sent.extend_from_slice(&bytes);
        }
        let (Some(to), Some(from)) = (&mut self.to_image, &mut self.from_image) else {
            return Err(PilError::Closed);
        };
        let mut replies = vec![0u8; bytes.len()];
        let io = to
            .write_all(&bytes)
            .and_then(|()| from.read_exact(&mut replies));
        if let Err(e) = io {
            return Err(self.failure(requests.first().copied(), e.to_string()));
        }
        self.requests += requests.len();
        Ok(replies
            .chunks_exact(RECORD_BYTES)
            .map(|c| {
                let mut b = [0; RECORD_BYTES];
                b.copy_from_slice(c);
                protocol::record_from_bytes(&b)
            })
            .collect())
    }

    /// Closes the pipes and waits for QEMU (which exits by itself after the
    /// `END` request); an error if it did not exit with status 0.
    pub fn finish(mut self) -> Result<(), PilError> {
        self.to_image = None;
        self.from_image = None;
        let status = self.wait();
        match status {
            Some(s) if s.success() => Ok(()),
            other => Err(self.failure(None, format!("QEMU ended with {other:?}"))),
        }
    }

    /// The session directory (removed on drop unless `PIL_KEEP` is set).
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// QEMU's exit status (the watchdog kills it at the deadline).
    fn wait(&mut self) -> Option<ExitStatus> {
        loop {
            if let Some(s) = self.child.lock().ok()?.try_wait().ok()? {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// The lock step broke (at request `at`, for `reason`): the error, with
    /// how QEMU ended and its output (QEMU is stopped first).
    fn failure(&mut self, at: Option<Request>, reason: String) -> PilError {
        let ended = match self.child.lock() {
            Ok(mut c) => match c.try_wait() {
                Ok(Some(status)) => format!("QEMU had ended ({status})"),
                _ => {
                    let _ = c.kill();
                    let _ = c.wait();
                    "QEMU was still running (now stopped)".to_string()
                }
            },
            Err(_) => "QEMU's state is unknown".to_string(),
        };
        let log = std::fs::read_to_string(self.dir.join("qemu.log")).unwrap_or_default();
        PilError::LockStep {
            requests: self.requests,
            at,
            reason,
            qemu: format!("{ended}; its output:\n{log}"),
        }
    }
}

impl Drop for LockStep {
    fn drop(&mut self) {
        self.to_image = None;
        self.from_image = None;
        self.stop.store(true, Ordering::Relaxed);
        if let Some(w) = self.watchdog.take() {
            let _ = w.join();
        }
        if let Ok(mut c) = self.child.lock() {
            if !matches!(c.try_wait(), Ok(Some(_))) {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        if let Some(sent) = &self.sent {
            let _ = std::fs::write(self.dir.join("sent.bin"), sent);
            let _ = writeln!(
                std::io::stderr(),
                "PIL lock-step session kept in {} ({} requests in sent.bin)",
                self.dir.display(),
                self.requests
            );
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// The watchdog (see the [module docs](self)), until `stop`: once QEMU
/// has exited (or been killed at the deadline), it keeps the pipes unstuck.
fn watch(child: &Mutex<Child>, stop: &AtomicBool, dir: &Path) {
    let deadline = Instant::now() + SESSION_TIMEOUT;
    let mut ended = false;
    while !stop.load(Ordering::Relaxed) {
        if !ended {
            ended = match child.lock() {
                Ok(mut c) => match c.try_wait() {
                    Ok(Some(_)) | Err(_) => true,
                    Ok(None) if Instant::now() > deadline => {
                        let _ = c.kill();
                        let _ = c.wait();
                        true
                    }
                    Ok(None) => false,
                },
                Err(_) => true,
            };
        }
        if ended {
            // A host blocked opening one end returns once the other end has
            // been opened. Non-blocking opens never wait themselves (the
            // writer's fails at once while no reader is there, harmlessly),
            // so this is repeated until the host has given up.
            for (name, write) in [(protocol::INPUT_FILE, false), (protocol::OUTPUT_FILE, true)] {
                let _ = OpenOptions::new()
                    .read(!write)
                    .write(write)
                    .custom_flags(libc::O_NONBLOCK)
                    .open(session_file(dir, name));
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
