//! One reception, step by step: open the endpoint and read the header
//! ([`open`]); set the receiver up from it ([`Stream::new`]); take the
//! data frames ([`Stream::data`]) and the end of the stream
//! ([`Stream::end`]); judge what came back ([`Stream::outcome`]); publish
//! it under the names asked for ([`publish`]); report it
//! ([`Stream::report`]).

use std::path::PathBuf;
use std::time::Instant;

use chaomask_channel::{
    Crc, Data, End, Endpoint, Frame, FrameReceiver, Header, RecvOptions, UdpStats, WireFormat,
};
use chaomask_core::Params;
use chaomask_core::filter::Fir;
use chaomask_core::link::{Coupling, MaskState, Quant, Receiver, SlaveMap};

use crate::lock::{self, Crc32Note, LockTracker};
use crate::sink::{Finished, Sink};
use crate::{
    Evidence, Outcome, Result, RxArgs, RxError, RxReport, Trace, audio, checks, coupling_for,
    default_threshold, failed_name, max_gap, payload, report,
};

/// Receive one stream from `endpoint` and report it (see the module doc).
pub(crate) async fn receive(
    args: &RxArgs,
    endpoint: &Endpoint,
    opts: &RecvOptions,
    params: Params,
    model: String,
    opener: Option<payload::Opener>,
) -> Result<RxReport> {
    let (mut rxch, from, header) = open(args, endpoint, opts).await?;
    // Timed from the header on: waiting for the sender to connect is not
    // the receiver's work.
    let t0 = Instant::now();
    let mut setup = Setup::new(args, &header, params)?;
    let mut sink = open_sink(args, &header, setup.post.take(), opener)?;
    let mut stream = Stream::new(args, &header, &setup);
    let end = loop {
        let next = rxch.recv().await.map_err(|source| RxError::Broken {
            received: stream.expected,
            total: stream.total,
            source,
        })?;
        match next {
            None => break None,
            Some(Frame::Header(_)) => {
                return Err(RxError::protocol("a second header arrived mid-stream"));
            }
            Some(Frame::End(e)) => break Some(e),
            Some(Frame::Data(d)) => stream.data(&mut sink, &d, rxch.in_order())?,
        }
    };
    let mut notes = std::mem::take(&mut setup.notes);
    stream.end(&mut sink, end, endpoint, &mut notes)?;
    let file_failed = stream.integrity_notes(&rxch, &mut notes);
    let udp = rxch.udp_stats();
    let mut finished = sink.finish(max_gap(stream.received))?;
    let elapsed = t0.elapsed().as_secs_f64();
    let status = stream.outcome(&header, &finished, file_failed, &mut notes);
    let written = publish(args, status, &mut finished, &mut notes)?;
    Ok(stream.report(Reported {
        args,
        header: &header,
        setup: &setup,
        from,
        model,
        udp,
        status,
        finished,
        written,
        elapsed,
        notes,
    }))
}

/// Opens the endpoint (announcing the address bound, for port 0) and
/// reads the stream's header: the receiver, the name it reports the
/// reception from, the header.
async fn open(
    args: &RxArgs,
    endpoint: &Endpoint,
    opts: &RecvOptions,
) -> Result<(FrameReceiver, String, Header)> {
    let (mut rxch, bound) = FrameReceiver::bind_with(endpoint, opts, &audio::options(args))
        .await
        .map_err(|source| match endpoint {
            // A file's errors name the file already.
            Endpoint::File { .. } => RxError::Channel(source),
            _ => RxError::Endpoint {
                endpoint: args.from.clone(),
                source,
            },
        })?;
    // The report names the address actually bound (port 0 asks the OS).
    let from = match bound {
        Some(a) => format!("{}://{a}", endpoint.scheme()),
        None => args.from.clone(),
    };
    if bound.is_some() {
        // On stderr, so that stdout is the report alone (`--json | jq`).
        report::announce(&from);
    }
    audio::announce(&rxch)?;
    let header: Header = match rxch.recv().await.map_err(RxError::NoStream)? {
        Some(Frame::Header(h)) => h,
        Some(other) => {
            return Err(RxError::protocol(format!(
                "the stream did not start with a header (got {})",
                frame_name(&other)
            )));
        }
        None => return Err(RxError::EmptyStream),
    };
    Ok((rxch, from, header))
}

/// What the header and the flags decide before the first sample: the
/// masked state, the lock threshold, the coupling (and any mismatch with
/// the one the lead-in was sized for), the post-filter.
struct Setup {
    params: Params,
    mask: MaskState,
    thr: f64,
    coupling: Coupling,
    post: Option<Fir>,
    /// The coupling mismatch and the post-filter's note, first in the
    /// report's notes.
    notes: Vec<String>,
}

impl Setup {
    fn new(args: &RxArgs, header: &Header, params: Params) -> Result<Setup> {
        let mask = MaskState::from_number(header.masked_state).ok_or_else(|| {
            RxError::protocol(format!(
                "header names masked state {} (expected 1 or 3)",
                header.masked_state
            ))
        })?;
        let thr = args
            .sync_threshold
            .unwrap_or_else(|| default_threshold(&header.wire));
        let (coupling, mismatch) =
            coupling_for(&args.beta, args.sigma, header.design, &params, header.dt)?;
        args.verbosity.detail(format_args!(
            "chaomask-rx: stream: {}",
            report::stream_line(header, &coupling, thr)
        ));
        if let Some(m) = &mismatch
            && args.verbosity.normal()
        {
            eprintln!("warning: {m}");
        }
        let (post, post_note) = match &args.postfilter {
            Some(band) => {
                let (fir, note) = crate::sink::parse_band(band, header.sample_rate as f64)?;
                (Some(fir), note)
            }
            None => (None, None),
        };
        Ok(Setup {
            params,
            mask,
            thr,
            coupling,
            post,
            notes: mismatch.into_iter().chain(post_note).collect(),
        })
    }
}

/// Where the recovered samples go, for what the header says the stream
/// carries (its name checked against that first).
fn open_sink(
    args: &RxArgs,
    header: &Header,
    post: Option<Fir>,
    opener: Option<payload::Opener>,
) -> Result<Sink> {
    if let Some(p) = args
        .output
        .as_deref()
        .filter(|_| !args.output_is_stdout_spool)
    {
        checks::check_output_for(&header.kind, p)?;
    }
    Sink::new(
        header,
        args.output.as_deref(),
        args.reference.as_deref(),
        args.force,
        post,
        payload::PayloadOptions {
            opener,
            keep_ciphertext: args.keep_ciphertext.clone(),
        },
    )
}

/// The receiver and the stream's accounting while frames arrive.
struct Stream {
    receiver: Receiver,
    lock: LockTracker,
    crc: Crc32Note,
    running_crc: Crc,
    /// Samples the header plans (lead-in and message).
    total: u64,
    /// The next sample expected.
    expected: u64,
    frames: u64,
    lost: u64,
    /// Samples that carried data: what silence, CPU and disk are bounded
    /// by.
    received: u64,
    gaps: u64,
    /// Samples that arrived again (duplicates, overlaps) and were ignored.
    overlapped: u64,
    out: Vec<f64>,
    e2: Vec<f64>,
    trace: Option<Trace>,
}

impl Stream {
    fn new(args: &RxArgs, header: &Header, setup: &Setup) -> Stream {
        let y0 = chaomask_core::link::receiver_start(args.seed);
        let receiver = Receiver {
            slave: SlaveMap::with_coupling(
                setup.params,
                setup.coupling,
                header.dt,
                Quant::None,
                y0,
            ),
            mask: setup.mask,
        };
        Stream {
            receiver,
            lock: LockTracker {
                thr: setup.thr,
                lead_in: header.lead_in,
                ..LockTracker::default()
            },
            crc: Crc32Note::default(),
            running_crc: Crc::with_header(header),
            total: header.lead_in + header.message_len.unwrap_or(0),
            expected: 0,
            frames: 0,
            lost: 0,
            received: 0,
            gaps: 0,
            overlapped: 0,
            out: Vec::new(),
            e2: Vec::new(),
            trace: args.record_trace.then(Trace::default),
        }
    }

    /// One data frame: a gap before it is loss (UDP; refused on a
    /// transport that delivers in order), an overlap is ignored, the rest
    /// goes through the receiver into the sink.
    fn data(&mut self, sink: &mut Sink, d: &Data, in_order: bool) -> Result<()> {
        self.frames += 1;
        let mut pairs: &[[f64; 2]] = &d.pairs;
        let mut first = d.first_sample;
        let expected = self.expected;
        if first > expected && in_order {
            return Err(RxError::protocol(format!(
                "frames out of order: a frame starts at sample {first} where sample {expected} was next (this transport delivers in order: the sender skipped or swapped frames)"
            )));
        }
        if first > expected {
            self.gap(sink, first)?;
        } else if first < expected {
            // Overlap (a duplicate the transport let through): keep the
            // new part. The stream CRC still covers exactly the samples
            // used, in order, so it is still checked: a duplicate must
            // not switch it off.
            let skip = (expected - first).min(pairs.len() as u64) as usize;
            pairs = &pairs[skip..];
            first += skip as u64;
            self.overlapped += skip as u64;
        }
        if pairs.is_empty() {
            return Ok(());
        }
        self.running_crc.update(d.format, pairs);
        self.received += pairs.len() as u64;
        self.out.resize(pairs.len(), 0.0);
        self.e2.resize(pairs.len(), 0.0);
        self.receiver
            .process_into(pairs, &mut self.out, &mut self.e2);
        if let Some(t) = self.trace.as_mut() {
            t.unmasked.extend_from_slice(&self.out);
            t.e2.extend_from_slice(&self.e2);
        }
        self.lock.push(first, &self.e2);
        sink.push(first, &self.out)?;
        self.expected = first + pairs.len() as u64;
        Ok(())
    }

    /// Samples missing before `first`: lost, within what the samples
    /// received so far bound.
    fn gap(&mut self, sink: &mut Sink, first: u64) -> Result<()> {
        let (expected, received, total) = (self.expected, self.received, self.total);
        let gap = first - expected;
        if gap > max_gap(received) || first > total {
            return Err(RxError::protocol(format!(
                "frame claims to start at sample {first}, {gap} samples after the last one (at most {} may be missing after {received} received, of {total} planned)",
                max_gap(received).min(total.saturating_sub(expected))
            )));
        }
        self.receiver.skip(gap);
        if let Some(t) = self.trace.as_mut() {
            t.unmasked.resize(t.unmasked.len() + gap as usize, f64::NAN);
            t.e2.resize(t.e2.len() + gap as usize, f64::NAN);
        }
        sink.gap(expected, gap)?;
        self.lock.gap(first);
        self.lost += gap;
        self.gaps += 1;
        self.crc.broken = true;
        Ok(())
    }

    /// The end of the stream: its end frame's totals and CRC, a lost tail,
    /// or (TCP, files, audio) a stream that closed without one.
    fn end(
        &mut self,
        sink: &mut Sink,
        end: Option<End>,
        endpoint: &Endpoint,
        notes: &mut Vec<String>,
    ) -> Result<()> {
        let total = self.total;
        match end {
            Some(e) => {
                if e.total_samples != total {
                    notes.push(format!(
                        "end frame says {} samples, header planned {total}",
                        e.total_samples
                    ));
                }
                if self.expected < total {
                    // A lost tail (or a sender that stopped short of its
                    // plan).
                    self.lost_tail(sink)?;
                    self.crc.broken = true;
                }
                if !self.crc.broken
                    && !matches!(endpoint, Endpoint::File { .. } | Endpoint::Audio { .. })
                {
                    self.crc.ok = Some(self.running_crc.value() == e.crc32);
                }
            }
            None if matches!(endpoint, Endpoint::Udp { .. }) => {
                notes.push(
                    "the end frame never arrived (lost); stopped after the idle timeout".into(),
                );
                if self.expected < total {
                    self.lost_tail(sink)?;
                }
            }
            None => {
                return Err(RxError::Truncated {
                    received: self.expected,
                    total,
                });
            }
        }
        Ok(())
    }

    /// The samples after the last received, to the planned total: lost
    /// (filled with silence when what arrived bounds them).
    fn lost_tail(&mut self, sink: &mut Sink) -> Result<()> {
        let tail = self.total - self.expected;
        if tail <= max_gap(self.received) {
            sink.gap(self.expected, tail)?;
        }
        self.lost += tail;
        Ok(())
    }

    /// Notes on duplicates and the stream CRC, and a transmission file's
    /// own per-block checksums; whether the file failed them.
    fn integrity_notes(&self, rxch: &FrameReceiver, notes: &mut Vec<String>) -> bool {
        if self.overlapped > 0 {
            notes.push(format!(
                "{} samples arrived again and were ignored (the first copy is used)",
                self.overlapped
            ));
        }
        if self.crc.ok == Some(false) {
            notes.push("CRC mismatch: the samples were altered in transit".into());
        }
        let Some(fi) = rxch.file_integrity() else {
            return false;
        };
        if !fi.verified {
            notes.push(
                "the file carries no checksums (written before they existed, or rewritten by another program): its samples cannot be verified".into(),
            );
            return true;
        }
        if let Some((from, to)) = fi.first_bad {
            notes.push(format!(
                "{} of {} blocks fail their checksum, the first at samples {from}..{to}: the file was altered",
                fi.bad_blocks, fi.blocks
            ));
            return true;
        }
        false
    }

    /// What the reception came to, with the notes on lock, level and
    /// divergence that explain it.
    fn outcome(
        &self,
        header: &Header,
        finished: &Finished,
        file_failed: bool,
        notes: &mut Vec<String>,
    ) -> Outcome {
        let lock = &self.lock;
        let fs = header.sample_rate as f64;
        if lock.locked_at_message == Some(false) {
            notes.push(format!(
                "the receiver had not locked (|e2| >= {:e}) when the message started: wrong key, beta, or too short a lead-in",
                lock.thr
            ));
        }
        if let Some(note) = gain_under_the_wire(header) {
            notes.push(note);
        }
        if let Some(n) = lock.diverged_at {
            notes.push(format!(
                "the receiver diverged at sample {n} ({:.4} s): |e2| was not finite or above {:e} (a sync signal of infinities, NaN or huge values)",
                n as f64 / fs,
                lock::DIVERGED_E2
            ));
        }
        let crc_failed = self.crc.ok == Some(false) || file_failed;
        let status = Evidence {
            received: self.received,
            lost: self.lost,
            crc_failed,
            text_failed: finished.scores.text_crc_ok == Some(false),
            locked: lock.locked_at_message == Some(true),
            diverged: lock.diverged_at.is_some(),
            payload: finished.payload.as_ref().map(|p| p.verdict),
        }
        .outcome();
        if let Some(p) = &finished.payload
            && p.verdict == payload::Verdict::Ok
            && (self.lost > 0 || crc_failed)
        {
            notes.push(format!(
                "the payload decoded whole{} despite the damage above: the error correction repaired it",
                if p.authenticated == Some(true) {
                    " and age authenticated it"
                } else {
                    ""
                }
            ));
        }
        status
    }

    /// The report of a finished reception.
    fn report(self, r: Reported<'_>) -> RxReport {
        let (lock, header, finished) = (&self.lock, r.header, r.finished);
        let fs = header.sample_rate as f64;
        let sync_time_s = match lock.last_unlocked_lead {
            None => Some(0.0),
            Some(n) if lock.locked_at_message == Some(true) => Some((n + 1) as f64 / fs),
            Some(_) => None,
        };
        let resync: Vec<f64> = lock.resyncs.iter().map(|&n| n as f64 / fs).collect();
        let udp = r.udp;
        let coupling = r.setup.coupling;
        RxReport {
            status: r.status,
            exit_code: r.status.code(),
            samples_received: self.received,
            from: r.from,
            model: r.model,
            beta: match coupling {
                Coupling::Held { beta } => Some(beta),
                Coupling::Injection { .. } => None,
            },
            coupling: coupling.to_string(),
            seed: r.args.seed,
            kind: header.kind.name().to_string(),
            masked_state: header.masked_state,
            sample_rate: header.sample_rate,
            dt: header.dt,
            wire: header.wire.name().to_string(),
            lead_in: header.lead_in,
            samples: self.expected,
            message_samples: header.message_len.unwrap_or(0),
            frames: self.frames,
            frames_lost: udp.map(|u| u.lost_frames).unwrap_or(0),
            samples_lost: self.lost,
            duplicates: udp.map(|u| u.duplicates).unwrap_or(0),
            reordered: udp.map(|u| u.reordered).unwrap_or(0),
            ignored_datagrams: udp.map(|u| u.foreign + u.strays).unwrap_or(0),
            gaps: self.gaps,
            resync_max_s: resync.iter().copied().reduce(f64::max),
            resync_mean_s: (!resync.is_empty())
                .then(|| resync.iter().sum::<f64>() / resync.len() as f64),
            sync_threshold: lock.thr,
            sync_time_s,
            locked_at_message: lock.locked_at_message.unwrap_or(false),
            residual_e2_rms: if lock.e2_n > 0 {
                (lock.e2_sum2 / lock.e2_n as f64).sqrt()
            } else {
                0.0
            },
            residual_e2_max: lock.e2_max,
            crc_ok: self.crc.ok,
            scores: finished.scores,
            scored: finished.scored,
            payload: finished.payload,
            output: r.written.map(|p| p.display().to_string()),
            elapsed_s: r.elapsed,
            realtime_factor: self.expected as f64 / fs / r.elapsed.max(1e-9),
            notes: r.notes.into_iter().chain(finished.notes).collect(),
            trace: self.trace,
        }
    }
}

/// What [`Stream::report`] reports besides the stream's own accounting.
struct Reported<'a> {
    args: &'a RxArgs,
    header: &'a Header,
    setup: &'a Setup,
    from: String,
    model: String,
    udp: Option<UdpStats>,
    status: Outcome,
    finished: Finished,
    written: Option<PathBuf>,
    elapsed: f64,
    notes: Vec<String>,
}

/// Writes what came back under the names asked for, only from a good
/// reception (`--keep-failed` keeps a failed non-payload one as
/// `NAME.failed.EXT`): the ciphertext (`--keep-ciphertext`) and the
/// output. Returns where the output went.
fn publish(
    args: &RxArgs,
    status: Outcome,
    finished: &mut Finished,
    notes: &mut Vec<String>,
) -> Result<Option<PathBuf>> {
    let is_payload = finished.payload.is_some();
    let kept_ciphertext = match (finished.ciphertext.take(), &args.keep_ciphertext) {
        (Some(c), Some(path)) if status == Outcome::Ok => {
            c.commit(path, args.force)?;
            Some(path.clone())
        }
        _ => None,
    };
    if let Some(p) = finished.payload.as_mut()
        && kept_ciphertext.is_none()
    {
        p.ciphertext = None;
    }
    let written = match (finished.output.take(), &args.output) {
        (Some(o), Some(path)) if status == Outcome::Ok => {
            o.commit(path, args.force)?;
            Some(path.clone())
        }
        (Some(o), Some(path)) if args.keep_failed && !is_payload => {
            let kept = failed_name(path);
            o.commit(&kept, args.force)?;
            notes.push(format!(
                "kept the failed reception as {} (--keep-failed)",
                kept.display()
            ));
            Some(kept)
        }
        (_, Some(path)) if is_payload => {
            notes.push(format!(
                "nothing written to {}: the reception failed ({}); a payload is written only whole (--keep-failed does not apply)",
                path.display(),
                status.describe(),
            ));
            None
        }
        (_, Some(path)) => {
            notes.push(format!(
                "nothing written to {}: the reception failed ({}); --keep-failed keeps it as {}",
                path.display(),
                status.describe(),
                failed_name(path).display()
            ));
            None
        }
        (_, None) => None,
    };
    Ok(written)
}

/// A note when the header's message gain puts the message's full scale
/// under one step of the wire (16-bit: the masked channel's step; floats:
/// the rounding of a carrier of unit size, about what x1 and x3 are): the
/// recovered message is then mostly the wire's rounding. A transmitter of
/// this project refuses such a level; another one, or a hand-made
/// header, may not.
fn gain_under_the_wire(h: &Header) -> Option<String> {
    let step = match h.wire {
        WireFormat::Pcm16 { masked_scale, .. } => masked_scale / 32767.0,
        WireFormat::F32 => f64::from(f32::EPSILON),
        WireFormat::F64 => f64::EPSILON,
    };
    (h.msg_gain.abs() < step).then(|| {
        format!(
            "the header's message gain {:e} is under one step of the {} wire ({step:.1e}): the message sits below what the wire resolves, and what comes back is mostly its rounding",
            h.msg_gain,
            h.wire.name()
        )
    })
}

fn frame_name(f: &Frame) -> &'static str {
    match f {
        Frame::Header(_) => "a header",
        Frame::Data(_) => "a data frame",
        Frame::End(_) => "an end frame",
    }
}
