//! The reference of the Python controller's bit-identity test
//! (`python/tests/test_controller.py`): `gfm_firmware::Controller<f32>`
//! driven from Rust by a script, one command per line on stdin, numbers as
//! the hexadecimal bits of `f32`s:
//!
//! ```text
//! enable | start | disable | reset
//! pq P Q            set_power_references      -> "ok" or "err FIELD"
//! ff F              set_feedforward (0 off, inf unfiltered) -> "ok" or "err FIELD"
//! tick IA IB IC VA VB VC VDC                  -> one line, below
//! ```
//!
//! A tick's line: the bits of `duty[0..3]`, `e_ref_dq_v.re/.im`, then
//! `gates_enabled` (0/1), the status name (the CSV's), then the bits of the
//! telemetry `theta_rad omega_rad_s e_pu p_pu q_pu i_dq_a.re/.im
//! v_dq_v.re/.im i_ref_dq_a.re/.im i_va_dq_a.re/.im`.
//!
//! Usage: `gfm-va-replay CONVERTER.toml < script > outputs`.

use gfm_firmware::{Controller, Feedforward, Measurements, Params};
use plant_sim::engine::StatusCode;
use plant_sim::scenario::load_converter;
use std::fmt;
use std::io::{BufRead, BufWriter, Write};
use std::process::ExitCode;

/// A script line refused.
#[derive(Debug)]
enum ScriptError {
    /// A number that is not the hexadecimal bits of an `f32`.
    Bits {
        word: String,
        source: std::num::ParseIntError,
    },
    /// A command with fewer numbers than it takes.
    MissingArgument,
    /// Not one of the commands.
    UnknownCommand(String),
}

impl fmt::Display for ScriptError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Bits { word, source } => {
                write!(f, "{word:?}: not the hex bits of an f32 ({source})")
            }
            Self::MissingArgument => f.write_str("missing argument"),
            Self::UnknownCommand(c) => write!(f, "unknown command {c:?}"),
        }
    }
}

fn bits(word: &str) -> Result<f32, ScriptError> {
    u32::from_str_radix(word, 16)
        .map(f32::from_bits)
        .map_err(|source| ScriptError::Bits {
            word: word.to_owned(),
            source,
        })
}

fn hex(x: f32) -> String {
    format!("{:08x}", x.to_bits())
}

fn line(c: &mut Controller<f32>, words: &[&str]) -> Result<Option<String>, ScriptError> {
    let num = |i: usize| {
        words
            .get(i)
            .ok_or(ScriptError::MissingArgument)
            .and_then(|w| bits(w))
    };
    let set = |r: Result<(), gfm_firmware::ParamError>| match r {
        Ok(()) => "ok".to_owned(),
        Err(e) => format!("err {}", e.param.name()),
    };
    Ok(match words.first().copied() {
        Some("enable") => {
            c.enable();
            None
        }
        Some("start") => {
            c.start();
            None
        }
        Some("disable") => {
            c.disable();
            None
        }
        Some("reset") => {
            c.reset();
            None
        }
        Some("pq") => Some(set(c.set_power_references(num(1)?, num(2)?))),
        Some("ff") => Some(set(c.set_feedforward(Feedforward::from_f_ff_hz(num(1)?)))),
        Some("tick") => {
            let m = Measurements {
                i_abc_a: [num(1)?, num(2)?, num(3)?],
                v_abc_v: [num(4)?, num(5)?, num(6)?],
                v_dc_v: num(7)?,
            };
            let out = c.tick(&m);
            let t = c.telemetry();
            let mut f: Vec<String> = out.duty.iter().map(|&x| hex(x)).collect();
            f.extend([hex(out.e_ref_dq_v.re), hex(out.e_ref_dq_v.im)]);
            f.push(u8::from(out.gates_enabled).to_string());
            f.push(StatusCode::from_status(out.status).name().to_owned());
            for x in [t.theta_rad, t.omega_rad_s, t.e_pu, t.p_pu, t.q_pu] {
                f.push(hex(x));
            }
            for z in [t.i_dq_a, t.v_dq_v, t.i_ref_dq_a, t.i_va_dq_a] {
                f.extend([hex(z.re), hex(z.im)]);
            }
            Some(f.join(" "))
        }
        Some(other) => return Err(ScriptError::UnknownCommand(other.to_owned())),
        None => None,
    })
}

fn main() -> ExitCode {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: gfm-va-replay CONVERTER.toml < script");
        return ExitCode::from(2);
    };
    let params = match load_converter(&path) {
        Ok((p, _)) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut c = match Controller::new(&Params::<f32>::from_f64(&params)) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {path}: {e}");
            return ExitCode::from(2);
        }
    };
    let mut out = BufWriter::new(std::io::stdout().lock());
    for (n, text) in std::io::stdin().lock().lines().enumerate() {
        let text = match text {
            Ok(t) => t,
            Err(e) => {
                eprintln!("error: stdin: {e}");
                return ExitCode::from(1);
            }
        };
        let words: Vec<&str> = text.split_whitespace().collect();
        match line(&mut c, &words) {
            Ok(Some(reply)) => {
                if writeln!(out, "{reply}").is_err() {
                    return ExitCode::from(1);
                }
            }
            Ok(None) => {}
            Err(e) => {
                eprintln!("error: line {}: {e}", n + 1);
                return ExitCode::from(2);
            }
        }
    }
    if out.flush().is_err() {
        return ExitCode::from(1);
    }
    ExitCode::SUCCESS
}
