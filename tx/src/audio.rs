//! The transmitter's sound-card glue: the device's rate becomes the
//! simulation rate (the message is resampled to it, the chaos never is),
//! the signals' scale into `[-1, 1]`, the level meter and `--list-devices`.

use std::io::{IsTerminal, Write};
use std::sync::Arc;

use anyhow::{Context, Result};
use chaomask_channel::analog::AnalogScale;
use chaomask_channel::{AudioOptions, Endpoint, Levels, MeterFn};

use crate::{TxArgs, TxPlan};

/// `args` with `--rate` set to what the output device runs at, for an
/// `audio` endpoint (unchanged otherwise).
pub fn prepare(args: &TxArgs, endpoint: &Endpoint) -> Result<TxArgs> {
    let mut a = args.clone();
    if let Endpoint::Audio { device } = endpoint {
        let rate = chaomask_channel::negotiate_audio_rate(device.as_deref(), true, args.rate)
            .with_context(|| format!("opening {endpoint} for playback"))?;
        a.rate = Some(rate);
    }
    Ok(a)
}

/// How the two signals map into the card's `[-1, 1]`: the sync and the
/// masked state's attractor range (centred, so an AC-coupled path loses no
/// DC step) with 25 % headroom, plus the message's peak.
pub fn scale(plan: &TxPlan) -> AnalogScale {
    let s = &plan.stats;
    let k = plan.tx.mask.index();
    AnalogScale {
        sync_scale: 1.25 * s.max[1].abs().max(s.min[1].abs()),
        masked_center: 0.5 * (s.max[k] + s.min[k]),
        masked_scale: 1.25 * 0.5 * (s.max[k] - s.min[k]) + plan.msg_peak,
    }
}

/// The sound card's options for this transmission.
pub fn options(args: &TxArgs, plan: &TxPlan) -> AudioOptions {
    AudioOptions {
        rate: plan.header.sample_rate.into(),
        scale: Some(scale(plan)),
        meter: (!args.quiet && !args.json).then(|| meter("out")),
        ..AudioOptions::default()
    }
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
    let devs = chaomask_channel::list_audio_devices()?;
    if devs.is_empty() {
        println!("no audio devices");
    }
    for d in devs {
        let mark = match (d.default_input, d.default_output) {
            (true, true) => " (default input and output)",
            (true, false) => " (default input)",
            (false, true) => " (default output)",
            _ => "",
        };
        println!("audio:{}{mark}", d.id);
        if d.name != d.id {
            println!("    {}", d.name);
        }
        if let Some(c) = d.input {
            println!("    input:  {c}");
        }
        if let Some(c) = d.output {
            println!("    output: {c}");
        }
    }
    Ok(())
}
