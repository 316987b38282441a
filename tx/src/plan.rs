//! Everything the transmitter decides before the first sample: the key,
//! the time scale, the masking gain, the lead-in and the wire format.

use chaomask_channel::message::{MessageReader, Resampler, WavInfo};
use chaomask_channel::{
    Endpoint, Header, ImpairSpec, Impairments, MessageKind, PayloadInfo, WireFormat,
};
use chaomask_cli::{Model, finite, read_bounded};
use chaomask_core::link::{
    AttractorStats, Design, FullScale, LinkPlan, MaskState, MasterMap, Quant, Transmitter,
};
use chaomask_core::payload::{PayloadParams, theory};
use chaomask_core::text;

use crate::payload::{self, PayloadSource, Trial, measure_floor};

use crate::{Result, TxArgs, TxError};

/// Largest text file read (bytes).
pub const MAX_TEXT_FILE: u64 = chaomask_core::text::MAX_TEXT_BYTES as u64;

/// Slowest `--pace` (times real time): a tenth of real time.
pub const MIN_PACE: f64 = 0.1;
/// Fastest `--pace` (times real time).
pub const MAX_PACE: f64 = 1e6;

/// Where message samples come from.
pub enum MessageSource {
    /// A WAV, streamed (and resampled when the simulation rate differs).
    Audio {
        /// The WAV's reader (mono).
        reader: Box<MessageReader>,
        /// Resampling to the simulation rate, when it differs.
        resampler: Option<Resampler>,
        /// The reader has reached the WAV's end.
        done: bool,
    },
    /// Text symbols, produced as they are sent.
    Text(text::Symbols),
    /// A digital payload's levels, a superblock at a time.
    Payload(Box<PayloadSource>),
}

/// Which message the flags name.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Sel {
    Audio,
    Text,
    Payload,
    PayloadText,
}

/// What the transmitter chose for a payload (in its report).
#[derive(Debug, Clone, serde::Serialize)]
pub struct PayloadPlan {
    /// Bits per level symbol (1 to 16).
    pub bits_per_symbol: u8,
    /// `auto` (from the measured floor) or `set` (--bits-per-symbol N).
    pub chosen: &'static str,
    /// Interleaver depth (codewords).
    pub depth: u16,
    /// Bytes sent (the sealed file's when sealed).
    pub bytes: u64,
    /// Bytes of the input before sealing.
    pub plain_bytes: u64,
    /// What the payload holds: `payload-text`, `payload-file` or `sealed`.
    pub content: &'static str,
    /// What the payload was sealed to, if sealed.
    pub sealed_with: Option<&'static str>,
    /// The floor trial's recovered-level error RMS and maximum (level
    /// units, full scale ±1); none on the sound card.
    pub noise_floor: Option<f64>,
    /// The floor trial's largest recovered-level error (level units).
    pub noise_max: Option<f64>,
    /// The trial's symbol error rate at the chosen bits per symbol (with
    /// zero errors, the rule-of-three bound 3/n).
    pub trial_symbol_error_rate: Option<f64>,
    /// The codeword failure rate that symbol error rate implies.
    pub predicted_codeword_failure: Option<f64>,
    /// Payload bytes · 8 / samples: the rate, code and padding included.
    pub bits_per_sample: f64,
}

/// Everything `--bits-per-symbol` is chosen from.
struct PayloadChoice<'a> {
    params: &'a chaomask_core::Params,
    dt: f64,
    x0: [f64; 3],
    mask: MaskState,
    coupling: chaomask_core::link::Coupling,
    lead_in: u64,
    stats: &'a AttractorStats,
    level: f64,
    wire: &'a WireFormat,
    impair: Option<&'a ImpairSpec>,
    impair_seed: u64,
    fs: u32,
    seed: u64,
    audio: bool,
}

struct Chosen {
    bits: u8,
    gain: f64,
    floor: Option<payload::Floor>,
    auto: bool,
}

/// The RS codeword failure rate a trial's symbol errors imply at `bits`
/// per symbol, the noise `margin` times larger.
fn codeword_failure(f: &payload::Floor, bits: u8, margin: f64) -> f64 {
    theory::block_error_rate(theory::byte_error_rate(
        bits,
        f.symbol_error_rate(bits, margin),
    ))
}

impl PayloadChoice<'_> {
    /// The payload's level full scale at `bits`: its levels' RMS sits
    /// `--level-db` under the masked state's AC RMS (audio's rule).
    fn gain(&self, bits: u8) -> Result<f64> {
        let pam = chaomask_core::payload::Pam::new(bits)?;
        Ok(self.level * self.stats.std[self.mask.index()] / pam.rms())
    }

    /// The floor a trial of this link measures at `bits`' level.
    fn floor(&self, bits: u8) -> Result<payload::Floor> {
        let gain = self.gain(bits)?;
        let wire = scaled_wire(*self.wire, self.stats, self.mask, gain);
        let impairments = match self.impair {
            Some(spec) => {
                build_impairments(spec, self.stats, self.mask, gain, self.fs, self.impair_seed)?
            }
            None => None,
        };
        Ok(measure_floor(Trial {
            params: *self.params,
            dt: self.dt,
            x0: self.x0,
            mask: self.mask,
            coupling: self.coupling,
            lead_in: self.lead_in,
            gain,
            wire: &wire,
            impairments,
            seed: self.seed,
        }))
    }

    fn choose(&self, bits: &str) -> Result<Chosen> {
        if bits != "auto" {
            let k: u8 = bits.parse().map_err(|_| {
                TxError::usage(format!(
                    "--bits-per-symbol `{bits}` is not a number from 1 to 16 or `auto`"
                ))
            })?;
            PayloadParams::new(k, chaomask_core::payload::DEFAULT_DEPTH)?;
            let floor = (!self.audio).then(|| self.floor(k)).transpose()?;
            return Ok(Chosen {
                bits: k,
                gain: self.gain(k)?,
                floor,
                auto: false,
            });
        }
        if self.audio {
            let k = payload::AUDIO_AUTO_BITS;
            return Ok(Chosen {
                bits: k,
                gain: self.gain(k)?,
                floor: None,
                auto: true,
            });
        }
        let margin = 10f64.powf(theory::DEFAULT_MARGIN_DB / 20.0);
        for k in (1..=chaomask_core::payload::MAX_BITS_PER_SYMBOL).rev() {
            let floor = self.floor(k)?;
            if codeword_failure(&floor, k, margin) <= theory::DEFAULT_TARGET_BLOCK_ERROR {
                return Ok(Chosen {
                    bits: k,
                    gain: self.gain(k)?,
                    floor: Some(floor),
                    auto: true,
                });
            }
        }
        Err(TxError::usage(format!(
            "--bits-per-symbol auto: even 1 bit per symbol fails on this link (recovery error RMS {:.3} of the level full scale at --level-db {}); raise --level-db or lower the impairments",
            self.floor(1)?.rms(),
            20.0 * self.level.log10()
        )))
    }
}

/// A transmission planned from the flags: everything decided before the
/// first sample, and the message source it streams from.
pub struct TxPlan {
    /// The oscillator model.
    pub model: Model,
    /// The stream header sent to the receiver.
    pub header: Header,
    /// The transmitter: master oscillator and masked state.
    pub tx: Transmitter,
    /// The master's start state `[x1, x2, x3]`.
    pub x0: [f64; 3],
    /// The link: time scale, carrier, statistics, the receiver coupling
    /// the lead-in was designed for and its exponent, the lead-in.
    pub link: LinkPlan,
    /// What the plan noted for the user (downmixing, resampling, ...).
    pub notes: Vec<String>,
    /// Largest |scaled message sample| (for the sound card's headroom).
    pub msg_peak: f64,
    /// The `--impair` specification, parsed.
    pub impair_spec: Option<chaomask_channel::ImpairSpec>,
    /// What the payload carries and at what rate (payloads only).
    pub payload: Option<PayloadPlan>,
    /// `--connect-timeout-s`, validated.
    pub connect_timeout: std::time::Duration,
    /// `--send-timeout-s`, validated.
    pub send_timeout: std::time::Duration,
    source: MessageSource,
    gain: f64,
    emitted: u64,
    /// Message samples produced but not yet handed out.
    pending: Vec<f64>,
    pending_pos: usize,
    msg_emitted: u64,
}

/// The flags checked before any work, and what they parse to.
struct Checked {
    connect_timeout: std::time::Duration,
    send_timeout: std::time::Duration,
    mask: MaskState,
    /// The wire asked for, before its 16-bit full scales are set.
    wire: WireFormat,
}

impl Checked {
    fn of(args: &TxArgs, endpoint: &Endpoint) -> Result<Checked> {
        if let Endpoint::File { path } = endpoint {
            chaomask_cli::refuse_overwriting_inputs(
                &[("--to", Some(path.as_path()))],
                &[
                    ("--input", args.input.as_deref()),
                    ("--text-file", args.text_file.as_deref()),
                    ("--key", args.model.key.as_deref()),
                ],
            )?;
        }
        finite("--level-db", args.level_db)?;
        if let Some(f) = args.carrier_hz {
            finite("--carrier-hz", f)?;
        }
        if let Some(b) = args.design_beta {
            finite("--design-beta", b)?;
        }
        if args.level_db > 20.0 || args.level_db < -200.0 {
            return Err(TxError::usage(format!(
                "--level-db = {} is outside [-200, 20] dB",
                chaomask_cli::show(args.level_db)
            )));
        }
        if args.frame_pairs == 0 || args.frame_pairs > 65_534 {
            return Err(TxError::usage(format!(
                "--frame-pairs = {} must be between 1 and 65534",
                args.frame_pairs
            )));
        }
        let connect_timeout = chaomask_cli::timeout("--connect-timeout-s", args.connect_timeout_s)?;
        let send_timeout = chaomask_cli::timeout("--send-timeout-s", args.send_timeout_s)?;
        if let Some(x) = args.pace
            && !(x.is_finite() && (MIN_PACE..=MAX_PACE).contains(&x))
        {
            return Err(TxError::usage(format!(
                "--pace = {} must be between {MIN_PACE} and {MAX_PACE} times real time",
                chaomask_cli::show(x)
            )));
        }
        let mask = MaskState::parse(&args.mask)
            .ok_or_else(|| TxError::usage(format!("--mask `{}` is not x1 or x3", args.mask)))?;
        let is_file = matches!(endpoint, Endpoint::File { .. });
        Ok(Checked {
            connect_timeout,
            send_timeout,
            mask,
            wire: wire_for(args.format.as_deref(), is_file)?,
        })
    }
}

/// `--format` for this endpoint (a file defaults to 16-bit PCM, the
/// network to f32).
fn wire_for(format: Option<&str>, is_file: bool) -> Result<WireFormat> {
    Ok(match (format, is_file) {
        (None, false) | (Some("f32"), _) => WireFormat::F32,
        (Some("f64"), false) => WireFormat::F64,
        (None, true) | (Some("pcm16"), true) => WireFormat::Pcm16 {
            sync_scale: 1.0,
            masked_center: 0.0,
            masked_scale: 1.0,
        },
        (Some("f64"), true) => {
            return Err(TxError::usage(
                "--format f64 is not available in a WAV file (use pcm16 or f32)",
            ));
        }
        (Some("pcm16"), false) => {
            return Err(TxError::usage(
                "--format pcm16 is only for file: endpoints (the network carries f32 or f64)",
            ));
        }
        (Some(other), _) => {
            return Err(TxError::usage(format!(
                "--format `{other}` is not f32, f64 or pcm16"
            )));
        }
    })
}

/// What the message is (audio, analog text, a payload of a text or a
/// file), and for audio its scan; the flags that do not apply refused.
fn select_message(args: &TxArgs) -> Result<(Sel, Option<AudioScan>)> {
    let as_payload = args.seal.is_some()
        || args.seal_passphrase_file.is_some()
        || args.sealed_input
        || args.as_bytes;
    if as_payload && args.symbol_len.is_some() {
        return Err(TxError::usage(
            "--symbol-len sends the text as analog symbols, which cannot be sealed or sent as bytes: leave it out",
        ));
    }
    let (sel, audio) = match (&args.input, &args.text, &args.text_file) {
        (Some(_), None, None) if as_payload => (Sel::Payload, None),
        (Some(path), None, None) => (Sel::Audio, Some(scan_audio(args, path)?)),
        (None, Some(_), None) | (None, None, Some(_)) if args.symbol_len.is_some() => {
            (Sel::Text, None)
        }
        (None, Some(_), None) | (None, None, Some(_)) => (Sel::PayloadText, None),
        _ => {
            return Err(TxError::usage(
                "give exactly one message: --input FILE, --text STRING or --text-file FILE",
            ));
        }
    };
    if matches!(sel, Sel::Audio) {
        // The payload's and the analog text's flags mean nothing for
        // audio: refused rather than silently ignored.
        let given = [
            (args.symbol_len.is_some(), "--symbol-len"),
            (args.bits_per_symbol != "auto", "--bits-per-symbol"),
            (
                args.depth != chaomask_core::payload::DEFAULT_DEPTH,
                "--depth",
            ),
        ];
        if let Some((_, flag)) = given.iter().find(|(set, _)| *set) {
            return Err(TxError::usage(format!(
                "{flag} is for a text or a file sent as a payload (--text, --as-bytes, --seal); the audio message {} takes none",
                args.input_name
                    .as_deref()
                    .or(args.input.as_deref())
                    .map(|p| p.display().to_string())
                    .unwrap_or_default()
            )));
        }
    }
    Ok((sel, audio))
}

/// The simulation's sample clock: `--rate`, else the message WAV's, else
/// 16 kHz; a downmix or a resampling noted.
fn sample_rate(args: &TxArgs, audio: Option<&AudioScan>, notes: &mut Vec<String>) -> Result<u32> {
    let fs = match (args.rate, audio) {
        (Some(r), _) => r,
        (None, Some(a)) => a.info.sample_rate,
        (None, None) => 16_000,
    };
    if !(1000..=1_000_000).contains(&fs) {
        return Err(TxError::usage(format!(
            "simulation rate {fs} Hz is outside 1000..=1000000 Hz"
        )));
    }
    if let Some(a) = audio {
        if a.info.channels > 1 {
            notes.push(format!("downmixed {} channels to mono", a.info.channels));
        }
        if a.info.sample_rate != fs {
            notes.push(format!(
                "resampled {} Hz -> {fs} Hz for the simulation (and back at the receiver)",
                a.info.sample_rate
            ));
        }
    }
    Ok(fs)
}

/// Time scale, statistics, receiver coupling and lead-in: the link plan
/// (core), the one place they are computed.
fn plan_link(args: &TxArgs, model: &Model, fs: u32, notes: &mut Vec<String>) -> Result<LinkPlan> {
    let p = model.params;
    let lead_override = match args.lead_in_s {
        Some(s) => {
            if !(0.0..=3600.0).contains(&s) {
                return Err(TxError::usage(format!(
                    "--lead-in-s = {} must be between 0 and 3600",
                    chaomask_cli::show(s)
                )));
            }
            Some((s * fs as f64).round() as u64)
        }
        None => None,
    };
    let want = match args.design_beta {
        Some(beta) => Design::Held { beta },
        None => Design::Injection {
            sigma: chaomask_core::link::DESIGN_SIGMA,
        },
    };
    let carrier_hz = args
        .carrier_hz
        .unwrap_or_else(|| chaomask_core::link::default_carrier_hz(fs as f64));
    let plan_error = |source| TxError::Plan {
        design: want.to_string(),
        fs,
        source,
    };
    let carrier_nu = match model.carrier_nu {
        Some(nu) => nu,
        None => chaomask_core::link::rms_frequency(&p).map_err(plan_error)?,
    };
    let link = LinkPlan::with_nu(
        &p,
        fs as f64,
        carrier_hz,
        carrier_nu,
        want,
        model.initial,
        lead_override,
    )
    .map_err(plan_error)?;
    if carrier_hz > fs as f64 / 6.0 {
        notes.push(format!(
            "carrier {} Hz is above fs/6 = {:.0} Hz: x3's band (up to 3x the peak) folds back above fs/2",
            carrier_hz,
            fs as f64 / 6.0
        ));
    }
    Ok(link)
}

/// `--impair`, parsed; packet impairments only on UDP.
fn impair_spec(args: &TxArgs, endpoint: &Endpoint) -> Result<Option<ImpairSpec>> {
    let Some(s) = &args.impair else {
        return Ok(None);
    };
    let spec: ImpairSpec = s.parse()?;
    if !spec.packet.is_none() && !matches!(endpoint, Endpoint::Udp { .. }) {
        return Err(TxError::usage(format!(
            "--impair `{s}`: loss, reorder and duplicate apply to udp:// endpoints only"
        )));
    }
    Ok(Some(spec))
}

/// The text of `--text` or `--text-file` (bounded), not empty.
fn text_bytes(args: &TxArgs) -> Result<Vec<u8>> {
    let bytes = match (&args.text, &args.text_file) {
        (Some(t), _) => t.as_bytes().to_vec(),
        (_, Some(path)) => read_bounded(path, MAX_TEXT_FILE)?.into_bytes(),
        _ => unreachable!("checked by select_message"),
    };
    if bytes.is_empty() {
        return Err(TxError::usage("the text message is empty"));
    }
    Ok(bytes)
}

/// The level check against the wire: refused when the wire's rounding
/// alone drowns the message, noted when it caps the recovery under 20 dB.
fn check_level(
    args: &TxArgs,
    wire: &WireFormat,
    link: &LinkPlan,
    mask: MaskState,
    notes: &mut Vec<String>,
) -> Result<()> {
    let level = 10f64.powf(args.level_db / 20.0);
    let floor_db = wire_floor_db(
        wire,
        &link.stats,
        mask,
        level * link.stats.std[mask.index()],
    );
    if floor_db < 0.0 {
        return Err(TxError::usage(format!(
            "--level-db {} puts the message under the {} wire's resolution: its rounding alone leaves the recovery at most {floor_db:.1} dB SNR ({})",
            args.level_db,
            wire.name(),
            match wire {
                WireFormat::Pcm16 { .. } => "use --format f32, or a higher --level-db",
                WireFormat::F32 => "use the f64 network wire, or a higher --level-db",
                WireFormat::F64 => "use a higher --level-db",
            }
        )));
    }
    if floor_db < 20.0 {
        notes.push(format!(
            "at --level-db {} the {} wire's rounding alone limits the recovery to about {floor_db:.1} dB SNR",
            args.level_db,
            wire.name()
        ));
    }
    Ok(())
}

/// The original message as the header describes it.
struct Original {
    sample_rate: u32,
    bits: u16,
    float: bool,
    /// Largest |scaled message sample| as sent.
    peak: f64,
}

/// A prepared message: what the header says of it and where its samples
/// come from.
struct Message {
    kind: MessageKind,
    source: MessageSource,
    gain: f64,
    /// Message samples after the lead-in.
    len: u64,
    /// The original's length (frames, bytes).
    orig_len: u64,
    text_amplitude: f64,
    symbol_len: u32,
    orig: Original,
}

impl Message {
    fn header(&self, link: &LinkPlan, mask: MaskState, wire: WireFormat) -> Header {
        Header {
            sample_rate: link.fs as u32,
            kind: self.kind,
            masked_state: mask.number(),
            lead_in: link.lead_in,
            message_len: Some(self.len),
            dt: link.dt,
            msg_gain: self.gain,
            wire,
            orig_sample_rate: self.orig.sample_rate,
            orig_bits: self.orig.bits,
            orig_float: self.orig.float,
            symbol_len: self.symbol_len,
            text_amplitude: self.text_amplitude,
            orig_len: self.orig_len,
            // The contract: the coupling the lead-in was sized for.
            design: link.design,
        }
    }
}

/// What every kind of message is prepared against.
struct MessageContext<'a> {
    args: &'a TxArgs,
    endpoint: &'a Endpoint,
    link: &'a LinkPlan,
    x0: [f64; 3],
    mask: MaskState,
    wire: &'a WireFormat,
    impair: Option<&'a ImpairSpec>,
}

impl MessageContext<'_> {
    /// `--level-db` as an amplitude ratio.
    fn level(&self) -> f64 {
        10f64.powf(self.args.level_db / 20.0)
    }

    /// A payload (a file's bytes, sealed or not, or `text`): its symbols
    /// at the bits per symbol the floor trial allows, and what was chosen.
    fn payload(
        &self,
        text: Option<Vec<u8>>,
        notes: &mut Vec<String>,
    ) -> Result<(Message, Option<PayloadPlan>)> {
        let (args, link) = (self.args, self.link);
        let prepared = payload::prepare(args, text)?;
        let choice = PayloadChoice {
            params: &link.params,
            dt: link.dt,
            x0: self.x0,
            mask: self.mask,
            coupling: link.coupling,
            lead_in: link.lead_in,
            stats: &link.stats,
            level: self.level(),
            wire: self.wire,
            impair: self.impair,
            impair_seed: args.impair_seed,
            fs: link.fs as u32,
            seed: args.seed,
            audio: matches!(self.endpoint, Endpoint::Audio { .. }),
        }
        .choose(&args.bits_per_symbol)?;
        if let (false, Some(f)) = (choice.auto, &choice.floor) {
            let margin = 10f64.powf(theory::DEFAULT_MARGIN_DB / 20.0);
            let fail = codeword_failure(f, choice.bits, margin);
            if fail > 1e-3 {
                notes.push(format!(
                    "--bits-per-symbol {}: this link's floor trial expects {:.1e} of the codewords to fail, so the receiver will likely refuse the payload (--bits-per-symbol auto picks what this link carries)",
                    choice.bits, fail
                ));
            }
        }
        let params = PayloadParams::new(choice.bits, args.depth)?;
        let info = PayloadInfo {
            bits_per_symbol: choice.bits,
            depth: args.depth,
            len: prepared.len,
            content: prepared.content,
        };
        let n = params.symbol_count(info.coded_len());
        let plan = PayloadPlan::of(&choice, args.depth, &prepared, info, n);
        let gain = choice.gain;
        let message = Message {
            kind: MessageKind::Payload(info),
            source: MessageSource::Payload(Box::new(PayloadSource::new(prepared, params))),
            gain,
            len: n,
            orig_len: info.len,
            text_amplitude: 0.0,
            symbol_len: 0,
            orig: Original {
                sample_rate: 0,
                bits: 0,
                float: false,
                peak: gain,
            },
        };
        Ok((message, Some(plan)))
    }

    /// An audio message: streamed from its WAV (resampled to the sample
    /// clock), at `--level-db` under the masked state's AC RMS.
    fn audio(&self, a: AudioScan, notes: &mut Vec<String>) -> Result<Message> {
        let (args, link) = (self.args, self.link);
        let fs = link.fs as u32;
        let path = args.input.as_ref().expect("audio path");
        let reader = Box::new(open_message(args, path)?);
        let resampler = if a.info.sample_rate != fs {
            Some(Resampler::new(a.info.sample_rate, fs)?)
        } else {
            None
        };
        let msg_len = if a.info.sample_rate != fs {
            (a.info.frames as f64 * fs as f64 / a.info.sample_rate as f64).round() as u64
        } else {
            a.info.frames
        };
        let state_rms = link.stats.std[self.mask.index()];
        let gain = link.gain(self.mask, args.level_db, a.rms);
        if gain * a.peak > 3.0 * state_rms {
            notes.push(format!(
                "message peaks reach {:.1} dB above the masked state's RMS",
                20.0 * (gain * a.peak / state_rms).log10()
            ));
        }
        Ok(Message {
            kind: MessageKind::Audio,
            source: MessageSource::Audio {
                reader,
                resampler,
                done: false,
            },
            gain,
            len: msg_len,
            orig_len: a.info.frames,
            text_amplitude: 0.0,
            symbol_len: 0,
            orig: Original {
                sample_rate: a.info.sample_rate,
                bits: a.info.bits,
                float: a.info.float,
                peak: gain * a.peak,
            },
        })
    }

    /// A text as analog ±1 symbols of `--symbol-len` samples a bit.
    fn text(&self) -> Result<Message> {
        let args = self.args;
        let bytes = text_bytes(args)?;
        let symbol_len = args.symbol_len.expect("Sel::Text has a symbol length");
        if symbol_len == 0 || symbol_len > 1 << 16 {
            return Err(TxError::usage(format!(
                "--symbol-len = {symbol_len} must be between 1 and 65536"
            )));
        }
        // Symbols of ±1, scaled by the gain like audio (of unit RMS).
        let amp = self.link.gain(self.mask, args.level_db, 1.0);
        let symbols = text::Symbols::new(&bytes, symbol_len as usize)?;
        let n = symbols.len() as u64;
        Ok(Message {
            kind: MessageKind::Text,
            source: MessageSource::Text(symbols),
            gain: amp,
            len: n,
            orig_len: bytes.len() as u64,
            text_amplitude: amp,
            symbol_len,
            orig: Original {
                sample_rate: 0,
                bits: 0,
                float: false,
                peak: amp,
            },
        })
    }
}

impl PayloadPlan {
    /// What the transmitter chose for `prepared`, for its report.
    fn of(
        choice: &Chosen,
        depth: u16,
        prepared: &payload::Prepared,
        info: PayloadInfo,
        symbols: u64,
    ) -> PayloadPlan {
        let floor = choice.floor.as_ref();
        PayloadPlan {
            bits_per_symbol: choice.bits,
            chosen: if choice.auto { "auto" } else { "set" },
            depth,
            bytes: prepared.len,
            plain_bytes: prepared.plain_len,
            content: MessageKind::Payload(info).name(),
            sealed_with: prepared.sealed_with,
            noise_floor: floor.map(|f| f.rms()),
            noise_max: floor.map(|f| f.max()),
            trial_symbol_error_rate: floor.map(|f| f.symbol_error_rate(choice.bits, 1.0)),
            predicted_codeword_failure: floor.map(|f| codeword_failure(f, choice.bits, 1.0)),
            bits_per_sample: 8.0 * prepared.len as f64 / symbols as f64,
        }
    }
}

struct AudioScan {
    info: WavInfo,
    rms: f64,
    peak: f64,
}

/// The message WAV at `path`, named in errors as the user gave it
/// (`standard input` for `--input -`).
fn open_message(args: &TxArgs, path: &std::path::Path) -> Result<MessageReader> {
    let name = args
        .input_name
        .clone()
        .unwrap_or_else(|| path.to_path_buf());
    let file =
        std::fs::File::open(path).map_err(|source| chaomask_channel::ChannelError::File {
            path: name.clone(),
            source,
        })?;
    Ok(MessageReader::from_reader(
        std::io::BufReader::with_capacity(64 * 1024, file),
        name,
    )?)
}

fn scan_audio(args: &TxArgs, path: &std::path::Path) -> Result<AudioScan> {
    let mut r = open_message(args, path)?;
    let info = r.info();
    let mut buf = Vec::with_capacity(1 << 16);
    let (mut s2, mut peak, mut n) = (0.0f64, 0.0f64, 0u64);
    loop {
        buf.clear();
        let got = r.read_mono(&mut buf, 1 << 16)?;
        if got == 0 {
            break;
        }
        for v in &buf {
            s2 += v * v;
            peak = peak.max(v.abs());
        }
        n += got as u64;
    }
    if n == 0 || s2 == 0.0 {
        return Err(TxError::SilentMessage(path.to_path_buf()));
    }
    Ok(AudioScan {
        info,
        rms: (s2 / n as f64).sqrt(),
        peak,
    })
}

impl TxPlan {
    /// Plans a transmission from the flags, in steps: the flags checked
    /// (`Checked::of`), the message chosen (`select_message`), the
    /// sample clock (`sample_rate`), the link planned (`plan_link`),
    /// the message prepared (`Message`), its level checked against the
    /// wire (`check_level`), and the header.
    pub fn new(args: &TxArgs, endpoint: &Endpoint) -> Result<TxPlan> {
        let checked = Checked::of(args, endpoint)?;
        let model = args.model.resolve()?;
        model.check_chaotic(true)?;
        let mut notes = Vec::new();
        let (sel, audio) = select_message(args)?;
        let fs = sample_rate(args, audio.as_ref(), &mut notes)?;
        let link = plan_link(args, &model, fs, &mut notes)?;
        let x0 = link.master_start(args.seed)?;
        let mask = checked.mask;
        // Parsed before the payload's floor trial, which runs them.
        let impair_spec = impair_spec(args, endpoint)?;
        let ctx = MessageContext {
            args,
            endpoint,
            link: &link,
            x0,
            mask,
            wire: &checked.wire,
            impair: impair_spec.as_ref(),
        };
        let (message, payload_report) = match sel {
            Sel::Payload => ctx.payload(None, &mut notes)?,
            Sel::PayloadText => ctx.payload(Some(text_bytes(args)?), &mut notes)?,
            Sel::Audio => (ctx.audio(audio.expect("audio scanned"), &mut notes)?, None),
            Sel::Text => (ctx.text()?, None),
        };
        let wire = scaled_wire(checked.wire, &link.stats, mask, message.orig.peak);
        check_level(args, &wire, &link, mask, &mut notes)?;
        let header = message.header(&link, mask, wire);
        header.validate().map_err(TxError::Header)?;
        let tx = Transmitter {
            master: MasterMap::new(model.params, link.dt, Quant::None, x0),
            mask,
        };
        Ok(TxPlan {
            impair_spec,
            payload: payload_report,
            connect_timeout: checked.connect_timeout,
            send_timeout: checked.send_timeout,
            msg_peak: message.orig.peak,
            model,
            header,
            tx,
            x0,
            link,
            notes,
            source: message.source,
            gain: message.gain,
            emitted: 0,
            pending: Vec::new(),
            pending_pos: 0,
            msg_emitted: 0,
        })
    }

    /// The sample-level impairments, built for this stream's signal levels.
    pub fn impairments(&self, args: &TxArgs) -> Result<Option<chaomask_channel::Impairments>> {
        let Some(spec) = &self.impair_spec else {
            return Ok(None);
        };
        build_impairments(
            spec,
            &self.link.stats,
            self.tx.mask,
            self.msg_peak,
            self.header.sample_rate,
            args.impair_seed,
        )
    }

    /// Samples the stream carries: the lead-in and the message.
    pub fn total_samples(&self) -> u64 {
        self.header.lead_in + self.header.message_len.unwrap_or(0)
    }

    /// Append up to `n` scaled message samples (zeros during the lead-in)
    /// to `out`; nothing once the stream is complete.
    pub fn next_block(&mut self, out: &mut Vec<f64>, n: usize) -> Result<()> {
        let lead = self.header.lead_in;
        let total = self.total_samples();
        while out.len() < n && self.emitted < total {
            if self.emitted < lead {
                let k = ((lead - self.emitted) as usize).min(n - out.len());
                out.extend(std::iter::repeat_n(0.0, k));
                self.emitted += k as u64;
                continue;
            }
            if self.pending_pos >= self.pending.len() {
                self.pending.clear();
                self.pending_pos = 0;
                self.refill()?;
                if self.pending.is_empty() {
                    // Source ran dry early (resampler rounding): pad with silence.
                    let k = ((total - self.emitted) as usize).min(n - out.len());
                    out.extend(std::iter::repeat_n(0.0, k));
                    self.emitted += k as u64;
                    self.msg_emitted += k as u64;
                    continue;
                }
            }
            let want = ((total - self.emitted) as usize).min(n - out.len());
            let avail = &self.pending[self.pending_pos..];
            let k = want.min(avail.len());
            out.extend(avail[..k].iter().map(|v| v * self.gain));
            self.pending_pos += k;
            self.emitted += k as u64;
            self.msg_emitted += k as u64;
        }
        Ok(())
    }

    fn refill(&mut self) -> Result<()> {
        match &mut self.source {
            MessageSource::Text(symbols) => {
                symbols.fill(&mut self.pending, 1 << 15);
            }
            MessageSource::Payload(p) => p.fill(&mut self.pending)?,
            MessageSource::Audio {
                reader,
                resampler,
                done,
            } => {
                let mut raw = Vec::with_capacity(1 << 15);
                // A resampler may hold a chunk back: read until it yields.
                while !*done && self.pending.is_empty() {
                    raw.clear();
                    let got = reader.read_mono(&mut raw, 1 << 15)?;
                    match resampler {
                        None => self.pending.extend_from_slice(&raw),
                        Some(r) if got == 0 => r.finish(&mut self.pending)?,
                        Some(r) => r.process(&raw, &mut self.pending)?,
                    }
                    if got == 0 {
                        *done = true;
                    }
                }
            }
        }
        Ok(())
    }
}

/// The best recovery SNR (dB) a wire's rounding of the masked channel
/// allows for a message of RMS `msg_rms` as sent: the message against the
/// rounding error's RMS (a uniform error of one step, `step / sqrt(12)`;
/// the step is the 16-bit file's full scale over 32767, or a float's unit
/// in the last place at the masked signal's RMS). An upper bound: the
/// sync channel's rounding perturbs the receiver too.
fn wire_floor_db(wire: &WireFormat, stats: &AttractorStats, mask: MaskState, msg_rms: f64) -> f64 {
    let k = mask.index();
    let step = match wire {
        WireFormat::Pcm16 { masked_scale, .. } => masked_scale / 32767.0,
        WireFormat::F32 => stats.rms[k] * f64::from(f32::EPSILON),
        WireFormat::F64 => stats.rms[k] * f64::EPSILON,
    };
    20.0 * (msg_rms / (step / 12f64.sqrt())).log10()
}

/// `wire` with the 16-bit file's full scales set for a stream of these
/// statistics, mask and message peak (the others unchanged).
fn scaled_wire(
    wire: WireFormat,
    stats: &AttractorStats,
    mask: MaskState,
    msg_peak: f64,
) -> WireFormat {
    match wire {
        WireFormat::Pcm16 { .. } => {
            let f = FullScale::of(stats, mask, msg_peak);
            WireFormat::Pcm16 {
                sync_scale: f.sync,
                masked_center: f.masked_center,
                masked_scale: f.masked,
            }
        }
        w => w,
    }
}

/// The sample-level impairments for a stream of these statistics, mask
/// and message peak: the same full scales as the 16-bit wire, so
/// `quantize:16` reproduces it exactly.
fn build_impairments(
    spec: &ImpairSpec,
    stats: &AttractorStats,
    mask: MaskState,
    msg_peak: f64,
    fs: u32,
    seed: u64,
) -> Result<Option<Impairments>> {
    if spec.samples.is_empty() {
        return Ok(None);
    }
    let k = mask.index();
    let f = FullScale::of(stats, mask, msg_peak);
    let ctx = chaomask_channel::ImpairContext {
        sample_rate: fs as f64,
        sync_rms: stats.std[1],
        masked_rms: stats.std[k],
        sync_full_scale: f.sync,
        masked_center: f.masked_center,
        masked_full_scale: f.masked,
    };
    Ok(Some(Impairments::new(spec, &ctx, seed)?))
}
