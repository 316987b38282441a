//! The transmitter's sound-card glue: the device's rate becomes the
//! simulation rate (the message is resampled to it, the chaos never is),
//! the signals' scale into `[-1, 1]`, the level meter and `--list-devices`.

use chaomask_channel::analog::AnalogScale;
use chaomask_channel::{AudioOptions, Endpoint};

use crate::{Result, TxArgs, TxError, TxPlan};

/// `args` with `--rate` set to what the output device runs at, for an
/// `audio` endpoint (unchanged otherwise).
pub fn prepare(args: &TxArgs, endpoint: &Endpoint) -> Result<TxArgs> {
    let mut a = args.clone();
    if let Endpoint::Audio { device } = endpoint {
        let rate = chaomask_channel::negotiate_audio_rate(device.as_deref(), true, args.rate)
            .map_err(|source| TxError::Endpoint {
                during: "opening for playback",
                endpoint: endpoint.to_string(),
                source,
            })?;
        a.rate = Some(rate);
    }
    Ok(a)
}

/// How the two signals map into the card's `[-1, 1]`: the sync and the
/// masked state's attractor range (centred, so an AC-coupled path loses no
/// DC step) with 25 % headroom, plus the message's peak.
pub fn scale(plan: &TxPlan) -> AnalogScale {
    let f = plan.link.full_scale(plan.tx.mask, plan.msg_peak);
    AnalogScale {
        sync_scale: f.sync,
        masked_center: f.masked_center,
        masked_scale: f.masked,
    }
}

/// The sound card's options for this transmission.
pub fn options(args: &TxArgs, plan: &TxPlan) -> AudioOptions {
    AudioOptions {
        rate: plan.header.sample_rate.into(),
        scale: Some(scale(plan)),
        meter: (args.verbosity.normal() && !args.json)
            .then(|| chaomask_channel::stderr_meter("out")),
        ..AudioOptions::default()
    }
}

/// `--list-devices`.
pub fn print_devices() -> Result<()> {
    print!(
        "{}",
        chaomask_channel::format_audio_devices(&chaomask_channel::list_audio_devices()?)
    );
    Ok(())
}
