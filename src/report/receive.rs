//! The legitimate receiver, twice over the same samples: the receiver
//! library itself (`chaomask_rx::receive_until`, in-process), for the
//! recovered file and the figures `chaomask rx` would report; and core's
//! receiver map with the same key, coupling and start, for the traces
//! the report draws (y2 − x2 and the carrier it reconstructs). Both run
//! the same arithmetic on the same decoded pairs, so the traces are the
//! receiver's own (`tests/report_browser.rs` checks the largest error
//! against the receiver's report); the receiver needs no hook for them.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use chaomask_channel::{Endpoint, MessageKind, RecvOptions};
use chaomask_rx::{RxArgs, RxReport};
use clap::Parser;

use crate::attack::AttackArgs;
use crate::attack::read::Transmission;
use crate::model::Model;

pub(super) struct Received {
    pub(super) report: RxReport,
    /// The file the receiver wrote (`recovered.EXT`, or
    /// `recovered.failed.EXT` when the reception failed).
    pub(super) file: Option<PathBuf>,
    /// |y2 − x2| at every sample, before each step (as the receiver sees it).
    pub(super) e2: Vec<f64>,
    /// `s − y_k` at every sample: the message times its gain once locked.
    pub(super) unmasked: Vec<f64>,
    /// The receiver's coupling in words.
    pub(super) coupling: String,
}

/// Runs the receiver on `path` (the transmission `t`) into `dir`.
pub(super) fn receive(
    a: &AttackArgs,
    model: &Model,
    path: &Path,
    t: &Transmission,
    dir: &Path,
) -> Result<Received> {
    let h = &t.header;
    let name = match h.kind {
        MessageKind::Audio => "recovered.wav",
        MessageKind::Text => "recovered.txt",
        MessageKind::Payload(_) => {
            anyhow::bail!(
                "{}: a digital payload transmission ({}); the report covers audio and analog text (--symbol-len) transmissions: for a payload, chaomask-rx --json reports its decoding (.payload) and chaomask attack what an eavesdropper gets",
                path.display(),
                h.kind.name()
            )
        }
    };
    let output = dir.join(name);
    // A reception that fails now must not leave last run's file looking
    // like this run's.
    for stale in [output.clone(), chaomask_rx::failed_name(&output)] {
        if stale.exists() {
            std::fs::remove_file(&stale)
                .with_context(|| format!("removing {}", stale.display()))?;
        }
    }
    let from = format!("file:{}", path.display());
    let seed = a.seed.to_string();
    let out = output.display().to_string();
    let mut argv = vec![
        "chaomask-rx",
        "--from",
        &from,
        "--output",
        &out,
        "--force",
        "--keep-failed",
        "--quiet",
        "--seed",
        &seed,
        "--beta",
        &a.beta,
    ];
    let reference = a.reference.as_ref().map(|p| p.display().to_string());
    if let Some(r) = &reference {
        argv.extend(["--reference", r]);
    }
    let mut args = RxArgs::try_parse_from(argv).context("the receiver's flags")?;
    args.model = a.model.clone();
    // The pictures plot this very run's unmasked state and sync error.
    args.record_trace = true;
    let endpoint = Endpoint::parse(&from)?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the receiver's runtime")?;
    // Nothing stops it but the end of the file: no signal handlers are
    // installed in this process (the command stays interruptible).
    let mut report = rt.block_on(chaomask_rx::receive_until(
        &args,
        &endpoint,
        &RecvOptions::default(),
        model.params,
        model.describe(),
        None,
        std::future::pending(),
    ))?;
    let file = report.output.as_ref().map(PathBuf::from);
    let trace = report
        .trace
        .take()
        .context("the receiver kept no trace of its run")?;
    anyhow::ensure!(
        trace.e2.len() == t.sync.len(),
        "the receiver's trace has {} samples, the transmission {}",
        trace.e2.len(),
        t.sync.len()
    );
    Ok(Received {
        // In words, without the gain's values (derived from the key).
        coupling: match a.beta.as_str() {
            "auto" => h.design.to_string(),
            b => format!("the paper's held u = beta e2, beta = {b}"),
        },
        report,
        file,
        e2: trace.e2,
        unmasked: trace.unmasked,
    })
}
