//! The receiver's sound-card glue: capture rate, level meter, the
//! "listening" line and `--list-devices`.

use std::io::{IsTerminal, Write};
use std::sync::Arc;

use anyhow::Result;
use chaomask_channel::{AudioOptions, FrameReceiver, Levels, MeterFn};

use crate::RxArgs;

/// The sound card's options for this capture.
pub fn options(args: &RxArgs) -> AudioOptions {
    AudioOptions {
        rate: args.rate,
        meter: (!args.quiet && !args.json).then(|| meter("in ")),
        ..AudioOptions::default()
    }
}

/// `chaomask-rx: listening on audio:DEVICE at RATE Hz` (flushed) once the
/// capture runs, so a parent process knows when to start the transmitter.
pub fn announce(rxch: &FrameReceiver) -> Result<()> {
    if let Some((dev, rate)) = rxch.audio_device() {
        let mut out = std::io::stdout().lock();
        writeln!(out, "chaomask-rx: listening on audio:{dev} at {rate} Hz")?;
        out.flush()?;
    }
    Ok(())
}

/// A level meter on stderr: a live line on a terminal, a line a second otherwise.
pub fn meter(label: &'static str) -> MeterFn {
    let tty = std::io::stderr().is_terminal();
    let n = std::sync::atomic::AtomicU64::new(0);
    Arc::new(move |l: &Levels| {
        let i = n.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let mut e = std::io::stderr().lock();
        if tty {
            let _ = write!(e, "\r  {label} {}", l.meter_line());
            let _ = e.flush();
        } else if i.is_multiple_of(10) {
            let _ = writeln!(e, "  {label} {}", l.meter_line());
        }
    })
}

/// `--list-devices`.
pub fn print_devices() -> Result<()> {
    for d in chaomask_channel::list_audio_devices()? {
        let mark = match (d.default_input, d.default_output) {
            (true, true) => " (default input and output)",
            (true, false) => " (default input)",
            (false, true) => " (default output)",
            _ => "",
        };
        println!("audio:{}{mark}", d.id);
        if let Some(c) = d.input {
            println!("    input:  {c}");
        }
        if let Some(c) = d.output {
            println!("    output: {c}");
        }
    }
    Ok(())
}
