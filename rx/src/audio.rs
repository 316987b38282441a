//! The receiver's sound-card glue: capture rate, level meter, the
//! "listening" line and `--list-devices`.

use chaomask_channel::{AudioOptions, FrameReceiver};

use crate::{Result, RxArgs};

/// The sound card's options for this capture.
pub fn options(args: &RxArgs) -> AudioOptions {
    AudioOptions {
        rate: args.rate,
        meter: (args.verbosity.normal() && !args.json)
            .then(|| chaomask_channel::stderr_meter("in ")),
        ..AudioOptions::default()
    }
}

/// `chaomask-rx: listening on audio:DEVICE at RATE Hz` on standard error
/// once the capture runs, so a parent process knows when to start the
/// transmitter.
pub fn announce(rxch: &FrameReceiver) -> Result<()> {
    if let Some((dev, rate)) = rxch.audio_device() {
        crate::report::announce(&format!("audio:{dev} at {rate} Hz"));
    }
    Ok(())
}

/// `--list-devices`.
pub fn print_devices() -> Result<()> {
    print!(
        "{}",
        chaomask_channel::format_audio_devices(&chaomask_channel::list_audio_devices()?)
    );
    Ok(())
}
