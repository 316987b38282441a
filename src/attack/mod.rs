//! `chaomask attack`: an eavesdropper who has a transmission file but not
//! the key. Everything used here is public: the two signals (sync x2 and
//! masked s = x_k + m) and the header sent in the clear (time step per
//! sample, masked state, lead-in, message length and gain, rates).
//!
//! The attacks, each a function from the public data to a message estimate:
//!
//! - [`integration_attack`]: in a jerk system x1 = ∫x2 dt, so `s − ∫x2`
//!   is the message plus an integration constant (taken from the lead-in,
//!   where there is no message) and a slow quadrature drift (high-passed).
//! - [`differentiation_attack`]: x3 = dx2/dt, so `s − dx2/dt`.
//! - [`spectral_attack`]: high-pass s above the band where the masked
//!   state's chaos has its power, estimated from the sync signal's spectrum
//!   (|X1|² = |X2|²/ω², |X3|² = ω²|X2|²).
//! - [`fit_params`] + a receiver with the fitted key: the six parameters
//!   least-squared from the sync signal alone, the unknown integration
//!   constant found by where f must switch (x1 = 0).
//! - [`multi_start`] (`--fit-starts N`): keys drawn from a box of plausible
//!   circuit values, polished on the receiver's own sync error, until that
//!   error is at the wire's floor; finds the key where the least squares
//!   start is too far off (the default 1 kHz carrier at 16 kHz).
//!
//! Beside them: the legitimate receiver with the right key, and "no
//! attack" (s / gain itself) for scale.
//!
//! On a digital payload (issue 13) every estimate goes through the payload
//! decoder the header describes; the best key-free row's bytes are written
//! out (`recovered.age` when sealed: public ciphertext) and, sealed,
//! examined for what they give without the identity (`payload.rs`).
//!
//! Layout: `read.rs` reads the transmission file, `score.rs` scores an
//! estimate and writes it out, `payload.rs` decodes a payload estimate and
//! examines a recovered age file, `report.rs` holds the report and prints
//! it; the command and its flags are here.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use chaomask_channel::message::read_message;
use chaomask_channel::{Endpoint, Header, MessageKind};
use chaomask_core::Params;
use chaomask_core::eavesdrop::MultiStart;
use chaomask_core::eavesdrop::search::max_abs_error;
use chaomask_core::eavesdrop::{
    chaos_band_edge, comb_attack, differentiation_attack, fit_params, highpass, integration_attack,
    integration6_attack, multi_start, no_attack, polish, receive, spectral_attack, sync_error,
};
use chaomask_core::link::{Coupling, MaskState};
use chaomask_core::metrics::snr_db;
use chaomask_core::text;
use clap::Args;

use crate::model::{Model, ModelArgs};
use crate::out::OutDir;

mod payload;
pub(crate) mod read;
mod report;
mod score;

use read::read_transmission;
pub use report::{AttackReport, FitReport};
use report::{print_report, wire_name};
pub use score::Row;
use score::{PayloadRun, Reference, Scorer, to_original};

#[derive(Args, Debug)]
pub struct AttackArgs {
    /// The transmission: file:PATH.wav (as written by `chaomask tx --to file:...`).
    #[arg(long)]
    pub from: String,
    /// The original message (WAV or text file), for the scores.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// The right key, for the legitimate receiver's row and to print beside
    /// the fitted parameters (the attacks never see it).
    #[command(flatten)]
    pub model: ModelArgs,
    /// Controller gain of the legitimate and the fitted-key receivers:
    /// `auto` (as `rx --beta auto`: the coupling the header names, designed
    /// for the discrete receiver map from each receiver's own key) or a
    /// number.
    #[arg(long, default_value = "auto", allow_hyphen_values = true)]
    pub beta: String,
    /// Seed for the receivers' initial state (as `rx --seed`).
    #[arg(long, default_value_t = 2)]
    pub seed: u64,
    /// Integration attack: high-pass cut-off (Hz) that removes the
    /// quadrature's slow drift; 0 keeps only the constant from the lead-in.
    /// (With the chaos near 1 kHz the drift, not the speech, owns the band
    /// below 20 Hz: 28.2 dB with 20 Hz against 10.0 dB without.)
    #[arg(long, default_value_t = 20.0)]
    pub detrend_hz: f64,
    /// Spectral attack: keep the masked signal above the first frequency
    /// past the chaos's peak where the chaos predicted from the sync signal
    /// is this many dB under the masked signal's power.
    #[arg(long, default_value_t = 10.0)]
    pub spectral_margin_db: f64,
    /// Multi-start key search: draw up to this many keys from a box of
    /// plausible circuit values, in batches of 10, polish each batch's best
    /// `--fit-keep` on the receiver's own sync error, and stop once that
    /// error is at the wire's floor (0: off).
    #[arg(long, default_value_t = 0)]
    pub fit_starts: usize,
    /// Multi-start: how many of the best draws are polished.
    #[arg(long, default_value_t = 8)]
    pub fit_keep: usize,
    /// Multi-start: seed of the key draws.
    #[arg(long, default_value_t = 1)]
    pub fit_seed: u64,
    /// Output folder for the recovered messages.
    #[arg(long, default_value = "out/attack")]
    pub out: PathBuf,
    /// Write into an output folder that holds other files.
    #[arg(long)]
    pub force: bool,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Also write an HTML report of the attacked transmission into this
    /// folder (see `chaomask report`; the key's values only with --show-key).
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// With --report: show the key's parameter values in the page.
    #[arg(long, requires = "report")]
    pub show_key: bool,
    #[command(flatten)]
    pub verbosity: chaomask_cli::Verbosity,
}

// ---------------------------------------------------------------- command

/// Sync samples the polish looks at: past the lead-in's lock, bounded.
fn polish_samples(h: &Header, len: usize) -> usize {
    (2 * h.lead_in as usize).clamp(4096, 60_000).min(len)
}

/// Most sync samples the parameter fit looks at.
const FIT_SAMPLES: usize = 200_000;

pub fn run(args: &AttackArgs) -> Result<()> {
    let a = attack(args, &args.out, args.force)?;
    a.out
        .write("attack.json", &serde_json::to_vec_pretty(&a.report)?)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&a.report)?);
    } else if args.verbosity.normal() {
        print_report(&a.report, &a.out.path);
    }
    if let Some(dir) = &args.report {
        let page = crate::report::for_attack(args, &a, dir)?;
        if args.verbosity.normal() {
            eprintln!("report: {}", page.display());
        }
    }
    Ok(())
}

/// An attacked transmission: the report, the public samples and where
/// the recovered messages were written.
pub(crate) struct Attacked {
    pub(crate) report: AttackReport,
    pub(crate) t: read::Transmission,
    pub(crate) out: OutDir,
}

/// Every attack on `args.from`, the recovered messages written into `out`.
pub(crate) fn attack(args: &AttackArgs, out: &std::path::Path, force: bool) -> Result<Attacked> {
    let path = transmission_path(args)?;
    let model = args.model.resolve()?;
    let t = read_transmission(&path)?;
    let h = t.header.clone();
    let fs = h.sample_rate as f64;
    if args.detrend_hz >= fs / 2.0 {
        bail!(
            "--detrend-hz = {} must be below half the sample rate ({} Hz)",
            args.detrend_hz,
            fs / 2.0
        );
    }
    let reference = read_reference(args, &h)?;
    let out = OutDir::open(out, force)?;
    let sc = Scorer {
        t: &t,
        reference,
        out,
        payload: PayloadRun::default(),
    };
    let y0 = chaomask_core::link::receiver_start(args.seed);

    let t0 = Instant::now();
    let beta = gain(args, &h, &model.params)?;
    let mut run = Run {
        args,
        t: &t,
        h,
        model: &model,
        sc,
        y0,
        beta,
        rows: Vec::new(),
    };
    run.legitimate_rows(t0)?;
    run.quadrature_rows()?;
    run.comb_rows()?;
    let cut = run.spectral_row()?;
    let fit_report = run.fit_rows()?;
    let multi = run.multi_start_row()?;
    let (report, out) = run.into_report(cut, fit_report, multi)?;
    Ok(Attacked { report, t, out })
}

/// The transmission file `--from` names, the flags checked that need no file.
fn transmission_path(args: &AttackArgs) -> Result<PathBuf> {
    let path = match Endpoint::parse(&args.from)? {
        Endpoint::File { path } => path,
        other => bail!(
            "--from {other}: the attack reads a transmission file (file:PATH.wav); record one with `chaomask tx --to file:PATH.wav`"
        ),
    };
    if !(args.detrend_hz.is_finite() && args.detrend_hz >= 0.0) {
        bail!("--detrend-hz = {} must be 0 or positive", args.detrend_hz);
    }
    if !(args.spectral_margin_db.is_finite() && (0.0..=200.0).contains(&args.spectral_margin_db)) {
        bail!(
            "--spectral-margin-db = {} must lie between 0 and 200",
            args.spectral_margin_db
        );
    }
    Ok(path)
}

/// The original message `--reference` names, read as the header's kind.
fn read_reference(args: &AttackArgs, h: &Header) -> Result<Reference> {
    Ok(match (&args.reference, h.kind) {
        (None, _) => Reference::None,
        (Some(p), MessageKind::Audio) => {
            let (info, x) =
                read_message(p).with_context(|| format!("reading reference {}", p.display()))?;
            if info.sample_rate != h.orig_sample_rate {
                bail!(
                    "reference {} is at {} Hz but the message was sent from {} Hz",
                    p.display(),
                    info.sample_rate,
                    h.orig_sample_rate
                );
            }
            Reference::Audio(x)
        }
        (Some(p), MessageKind::Text) => Reference::Text(
            chaomask_cli::read_bounded(p, text::MAX_TEXT_BYTES as u64)?.into_bytes(),
        ),
        (Some(p), MessageKind::Payload(info)) => {
            Reference::Payload(payload::read_reference(p, &info)?)
        }
    })
}

/// A receiver's gain designed from its own key, for the coupling the
/// (public) header names, exactly as `rx --beta` chooses it.
fn gain(args: &AttackArgs, h: &Header, p: &Params) -> chaomask_rx::Result<Coupling> {
    chaomask_rx::coupling_for(&args.beta, None, h.design, p, h.dt).map(|(c, _)| c)
}

/// One attack run: the flags, the public data, the scorer, the
/// legitimate receiver's start and gain, and the rows so far.
struct Run<'a> {
    args: &'a AttackArgs,
    t: &'a read::Transmission,
    h: Header,
    model: &'a Model,
    sc: Scorer<'a>,
    y0: [f64; 3],
    beta: Coupling,
    rows: Vec<Row>,
}

impl Run<'_> {
    /// The legitimate receiver with the right key (timed from `t0`), and
    /// "no attack" (s / gain) for scale.
    fn legitimate_rows(&mut self, t0: Instant) -> Result<()> {
        let (t, model) = (self.t, self.model);
        let est = receive(t, model.params, self.beta, self.y0)?;
        let mut row = self.sc.score(
            &format!("legitimate receiver ({})", model.source),
            "legitimate",
            &est,
            t0,
        )?;
        row.notes.push("the right key".into());
        self.rows.push(row);

        let t0 = Instant::now();
        let mut row = self
            .sc
            .score("no attack (s / gain)", "no-attack", &no_attack(t), t0)?;
        row.notes.push("for scale".into());
        self.rows.push(row);
        Ok(())
    }

    /// The quadrature attacks: integration (and its sixth-order form) on
    /// x1, differentiation on x3.
    fn quadrature_rows(&mut self) -> Result<()> {
        let (args, t, mask) = (self.args, self.t, self.t.mask);
        match mask {
            MaskState::X1 => {
                let t0 = Instant::now();
                let est = integration_attack(t, args.detrend_hz)?;
                let mut row =
                    self.sc
                        .score("integration: s - int x2 dt", "integration", &est, t0)?;
                row.notes.push(if args.detrend_hz > 0.0 {
                    format!(
                        "constant from the lead-in, drift high-passed at {} Hz",
                        args.detrend_hz
                    )
                } else {
                    "constant from the lead-in, no drift filter".into()
                });
                self.rows.push(row);
            }
            MaskState::X3 => {
                let t0 = Instant::now();
                let est = differentiation_attack(t);
                let mut row =
                    self.sc
                        .score("differentiation: s - dx2/dt", "differentiation", &est, t0)?;
                row.notes.push("five-point central difference".into());
                self.rows.push(row);
            }
        }
        if mask == MaskState::X1 {
            let t0 = Instant::now();
            let est = integration6_attack(t, 0.1);
            let mut row = self.sc.score(
                "integration, 6th order + quadratic detrend",
                "integration6",
                &est,
                t0,
            )?;
            row.notes
                .push("sixth-order quadrature; local quadratic trend over 0.1 s removed".into());
            self.rows.push(row);
        }
        Ok(())
    }

    /// The comb fits: the carrier's harmonics fitted with the fundamental
    /// from the sync signal, then from the masked signal alone.
    fn comb_rows(&mut self) -> Result<()> {
        let (t, h) = (self.t, &self.h);
        let fs = h.sample_rate as f64;
        for (from_sync, label, file) in [
            (true, "comb fit (fundamental from x2)", "comb-sync"),
            (
                false,
                "comb fit (from the masked signal alone)",
                "comb-masked",
            ),
        ] {
            let t0 = Instant::now();
            match comb_attack(t, from_sync) {
                Ok(c) => {
                    let mut row = self.sc.score(label, file, &c.estimate, t0)?;
                    row.notes.push(format!(
                        "fundamental {:.4} Hz ({:.6} cycles per time unit), {} harmonics, explaining {:.2} % of the {} signal's AC power",
                        c.f0 * fs,
                        c.f0 / h.dt,
                        c.harmonics,
                        100.0 * c.explained,
                        if from_sync { "sync" } else { "masked" }
                    ));
                    self.rows.push(row);
                }
                Err(e) => self.rows.push(Row {
                    name: file.into(),
                    attack: label.into(),
                    notes: vec![format!("comb fit failed: {e:#}")],
                    ..Row::default()
                }),
            }
        }
        Ok(())
    }

    /// The spectral attack: s high-passed above the chaos's band; the cut (Hz).
    fn spectral_row(&mut self) -> Result<f64> {
        let (args, t, h, mask) = (self.args, self.t, &self.h, self.t.mask);
        let fs = h.sample_rate as f64;
        let t0 = Instant::now();
        let cut = chaos_band_edge(&t.sync, &t.masked, mask, h.dt, args.spectral_margin_db) * fs;
        let est = spectral_attack(t, cut)?;
        let mut row = self
            .sc
            .score("spectral: high-pass s", "spectral", &est, t0)?;
        row.notes.push(format!(
            "cut {cut:.0} Hz (x{}'s chaos, predicted from the sync spectrum, {} dB under s above it)",
            mask.number(),
            args.spectral_margin_db
        ));
        if let (Reference::Audio(r), MessageKind::Audio, true) = (
            &self.sc.reference,
            h.kind,
            cut < h.orig_sample_rate as f64 / 2.0,
        ) {
            let ofs = h.orig_sample_rate as f64;
            let y = to_original(t, &est)?;
            let rb = highpass(r, cut, ofs)?;
            let b = snr_db(&rb, &y);
            row.notes.push(format!(
                "{b:.2} dB against the reference high-passed the same way"
            ));
        }
        self.rows.push(row);
        Ok(cut)
    }

    /// The parameter fit on the sync signal, then polished on the
    /// receiver's own sync error, each with a receiver holding that key.
    fn fit_rows(&mut self) -> Result<Option<FitReport>> {
        let (t, h, model) = (self.t, &self.h, self.model);
        let (beta, y0) = (self.beta, self.y0);
        let t0 = Instant::now();
        Ok(match fit_params(&t.sync, h.dt, FIT_SAMPLES) {
            Ok(f) => {
                // The eavesdropper designs its gain from its own fitted key.
                let fbeta = gain(self.args, h, &f.params).unwrap_or(beta);
                let est = receive(t, f.params, fbeta, y0)?;
                let mut row = self
                    .sc
                    .score("parameter fit + receiver", "fitted-key", &est, t0)?;
                let err = max_abs_error(&f.params, &model.params);
                row.notes.push(format!(
                    "least squares on {} sync samples; largest parameter error {err:.1e}",
                    t.sync.len().min(FIT_SAMPLES)
                ));
                self.rows.push(row);
                let t1 = Instant::now();
                let n = polish_samples(h, t.sync.len());
                let e_fit = sync_error(&t.sync, h.dt, f.params, fbeta, y0, n);
                let (pp, e_pol) = polish(&t.sync, h.dt, f.params, fbeta, y0, n);
                let est = receive(t, pp, fbeta, y0)?;
                let mut row = self.sc.score(
                    "parameter fit, polished + receiver",
                    "polished-key",
                    &est,
                    t1,
                )?;
                let perr = max_abs_error(&pp, &model.params);
                row.notes.push(format!(
                    "fit polished by minimising the receiver's own sync error ({e_fit:.1e} -> {e_pol:.1e} rms over {n} samples); largest parameter error {perr:.1e}"
                ));
                self.rows.push(row);
                Some(FitReport {
                    fitted: f.params,
                    polished: pp,
                    legitimate: model.params,
                    offset: f.offset,
                    rms_residual: f.rms_residual,
                    segments: f.segments,
                    max_abs_error_fitted: err,
                    max_abs_error_polished: perr,
                    sync_error_fitted: e_fit,
                    sync_error_polished: e_pol,
                    sync_error_legitimate: sync_error(&t.sync, h.dt, model.params, beta, y0, n),
                })
            }
            Err(e) => {
                self.rows.push(Row {
                    name: "fitted-key".into(),
                    attack: "parameter fit + receiver".into(),
                    notes: vec![format!("fit failed: {e:#}")],
                    ..Row::default()
                });
                None
            }
        })
    }

    /// The multi-start key search (`--fit-starts`), with a receiver holding
    /// the key it found; `None` when off.
    fn multi_start_row(&mut self) -> Result<Option<MultiStart>> {
        let (args, t, h, model) = (self.args, self.t, &self.h, self.model);
        let (beta, y0) = (self.beta, self.y0);
        Ok(if args.fit_starts > 0 {
            let t0 = Instant::now();
            let n = polish_samples(h, t.sync.len());
            let progress = chaomask_cli::Progress::new(
                "attack: key search",
                "keys",
                args.fit_starts as u64,
                args.verbosity,
            );
            let ms = multi_start(
                &t.sync,
                h.dt,
                y0,
                n,
                args.fit_starts,
                args.fit_keep.max(1),
                args.fit_seed,
                &|drawn| progress.set(drawn as u64),
            );
            progress.finish();
            let mbeta = gain(args, h, &ms.params).unwrap_or(beta);
            let est = receive(t, ms.params, mbeta, y0)?;
            let mut row = self.sc.score(
                "multi-start key search + receiver",
                "multi-start-key",
                &est,
                t0,
            )?;
            row.notes.push(format!(
                "{} of at most {} keys drawn (seed {}, {} batches, {} without a lockable gain, {} polished), {}: sync error {:.1e} rms over {n} samples; largest parameter error {:.1e}",
                ms.starts,
                ms.max_starts,
                ms.seed,
                ms.batches,
                ms.undesignable,
                ms.polished,
                if ms.found { "found" } else { "not found" },
                ms.sync_error,
                max_abs_error(&ms.params, &model.params)
            ));
            self.rows.push(row);
            Some(ms)
        } else {
            None
        })
    }

    /// The payload's examination, then the whole report; the output folder back.
    fn into_report(
        self,
        cut: f64,
        fit_report: Option<FitReport>,
        multi: Option<MultiStart>,
    ) -> Result<(AttackReport, OutDir)> {
        let Run {
            args,
            h,
            model,
            mut sc,
            beta,
            mut rows,
            ..
        } = self;
        let payload = sc.payload_report(&mut rows)?;
        let report = AttackReport {
            from: args.from.clone(),
            kind: h.kind.name().into(),
            masked_state: h.masked_state,
            wire: wire_name(&h.wire).into(),
            sample_rate: h.sample_rate,
            orig_sample_rate: h.orig_sample_rate,
            dt: h.dt,
            lead_in: h.lead_in,
            message_len: h.message_len.unwrap_or(0),
            msg_gain: h.msg_gain,
            reference: args.reference.as_ref().map(|p| p.display().to_string()),
            legitimate_key: model.source.clone(),
            coupling: beta.to_string(),
            seed: args.seed,
            spectral_cut_hz: cut,
            spectral_margin_db: args.spectral_margin_db,
            detrend_hz: args.detrend_hz,
            fit: fit_report,
            multi_start: multi,
            payload,
            rows,
        };
        Ok((report, sc.out))
    }
}
