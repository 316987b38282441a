//! The analog framing end to end in memory: transmitter map -> analog
//! encoder -> a simulated sound-card path (unknown gain, DC, latency, a
//! start aligned to nothing, f32 samples) -> decoder -> receiver map.
//! No sound card and no feature needed; `tests/audio.rs` at the top does
//! the same through a real audio server.

use chaomask_channel::analog::{AnalogDecoder, AnalogEncoder, AnalogScale, Levels};
use chaomask_channel::{
    ChannelError, Frame, Header, ImpairContext, Impairments, LinkDesign, MessageKind, WireFormat,
};
use chaomask_core::Params;
use chaomask_core::link::{
    AttractorStats, MaskState, MasterMap, Quant, Receiver, SlaveMap, Transmitter, dt_for_carrier,
};

const FS: u32 = 48_000;

struct Link {
    header: Header,
    scale: AnalogScale,
    msg: Vec<f64>,
    device: Vec<f32>,
}

/// A 2 s lead-in then `msg_s` seconds of a two-tone message at -30 dB
/// under x1 (or text symbols when `text` is given).
fn transmit(msg_s: f64, text: Option<&[u8]>) -> Link {
    let p = Params::PAPER;
    let dt = dt_for_carrier(0.1539, 1000.0, FS as f64).unwrap();
    let x0 = [0.758, -0.110, -0.861];
    let stats = AttractorStats::measure(&p, dt, x0, 100.0, 2000.0).unwrap();
    let amp = 10f64.powf(-30.0 / 20.0) * stats.rms[0];
    let lead_in = 2 * FS as u64;
    let (kind, body, symbol_len): (MessageKind, Vec<f64>, u32) = match text {
        Some(t) => (
            MessageKind::Text,
            chaomask_core::text::modulate(t, 64, 1.0).unwrap(),
            64,
        ),
        None => {
            let n = (msg_s * FS as f64) as usize;
            let w =
                |f: f64, i: usize| (2.0 * std::f64::consts::PI * f * i as f64 / FS as f64).sin();
            (
                MessageKind::Audio,
                (0..n)
                    .map(|i| 0.7 * w(440.0, i) + 0.3 * w(1250.0, i))
                    .collect(),
                0,
            )
        }
    };
    let mut msg = vec![0.0; lead_in as usize];
    msg.extend(body.iter().map(|v| v * amp));
    let header = Header {
        sample_rate: FS,
        kind,
        masked_state: 1,
        lead_in,
        message_len: Some(body.len() as u64),
        dt,
        msg_gain: amp,
        wire: WireFormat::F32,
        orig_sample_rate: if text.is_some() { 0 } else { FS },
        orig_bits: if text.is_some() { 0 } else { 16 },
        orig_float: false,
        symbol_len,
        text_amplitude: if text.is_some() { amp } else { 0.0 },
        orig_len: text.map(|t| t.len() as u64).unwrap_or(body.len() as u64),
        design: LinkDesign::Injection { sigma: 2.0 },
    };
    let scale = AnalogScale {
        sync_scale: 1.25 * stats.max[1].abs().max(stats.min[1].abs()),
        masked_center: 0.5 * (stats.max[0] + stats.min[0]),
        masked_scale: 1.25 * 0.5 * (stats.max[0] - stats.min[0]) + amp * 1.5,
    };
    let mut tx = Transmitter {
        master: MasterMap::new(p, dt, Quant::None, x0),
        mask: MaskState::X1,
    };
    let mut pairs = vec![[0.0; 2]; msg.len()];
    tx.process_into(&msg, &mut pairs);
    let mut enc = AnalogEncoder::new(FS);
    let mut device = Vec::new();
    enc.prelude(&header, &scale, &mut device).unwrap();
    for chunk in pairs.chunks(4096) {
        enc.payload(chunk, &mut device).unwrap();
    }
    enc.tail(&mut device);
    assert_eq!(enc.clipped, 0, "the encoder clipped");
    assert!(enc.peak < 0.95 && enc.peak > 0.5, "peak {}", enc.peak);
    Link {
        header,
        scale,
        msg: body,
        device,
    }
}

/// A noise floor of -80 dBFS costs the message SNR about 43 dB: see the
/// first test.
///
/// The path: `offset` samples of capture before the transmission starts,
/// then the impairments (on device samples), rounded to f32.
fn path(device: &[f32], spec: &str, offset: usize, noise_floor: f32) -> Vec<f32> {
    let ctx = ImpairContext {
        sample_rate: FS as f64,
        sync_rms: 0.3,
        masked_rms: 0.3,
        sync_full_scale: 1.0,
        masked_center: 0.0,
        masked_full_scale: 1.0,
    };
    let mut imp = Impairments::from_spec(spec, &ctx, 11).unwrap();
    let mut pairs: Vec<[f64; 2]> = std::iter::repeat_n([0.0; 2], offset)
        .chain(device.chunks_exact(2).map(|c| [c[0] as f64, c[1] as f64]))
        .collect();
    imp.process(&mut pairs);
    // A deterministic low-level hum in the silence, so that "zero" is not special.
    pairs
        .iter()
        .enumerate()
        .flat_map(|(i, p)| {
            let hum = noise_floor * ((i as f32) * 0.37).sin();
            [(p[0] as f32) + hum, (p[1] as f32) - hum]
        })
        .collect()
}

/// Decode in 1024-frame buffers, as a sound card delivers them.
fn receive(captured: &[f32]) -> Result<(AnalogDecoder, Vec<Frame>), ChannelError> {
    let mut dec = AnalogDecoder::new(FS);
    let mut frames = Vec::new();
    for buf in captured.chunks(2048) {
        dec.push(buf)?;
        while let Some(f) = dec.next_frame() {
            frames.push(f);
        }
    }
    Ok((dec, frames))
}

/// Runs the receiver map over the decoded frames; returns the recovered message.
fn unmask(h: &Header, frames: &[Frame]) -> Vec<f64> {
    let mut rx = Receiver {
        slave: SlaveMap::with_coupling(
            Params::PAPER,
            chaomask_core::link::design_coupling(
                &Params::PAPER,
                h.dt,
                chaomask_core::link::DESIGN_SIGMA,
            )
            .unwrap()
            .0,
            h.dt,
            Quant::None,
            [0.3, -0.2, 0.5],
        ),
        mask: MaskState::X1,
    };
    let mut rec = Vec::new();
    let mut expected = 0;
    for f in frames {
        if let Frame::Data(d) = f {
            assert_eq!(d.first_sample, expected);
            expected += d.pairs.len() as u64;
            let mut out = vec![0.0; d.pairs.len()];
            let mut e2 = vec![0.0; d.pairs.len()];
            rx.process_into(&d.pairs, &mut out, &mut e2);
            rec.extend(out);
        }
    }
    assert!(matches!(frames.last(), Some(Frame::End(e)) if e.total_samples == expected));
    rec.drain(..h.lead_in as usize);
    rec.iter().map(|v| v / h.msg_gain).collect()
}

fn snr_db(reference: &[f64], rec: &[f64]) -> f64 {
    let (mut s, mut e) = (0.0, 0.0);
    for (a, b) in reference.iter().zip(rec) {
        s += a * a;
        e += (a - b) * (a - b);
    }
    10.0 * (s / e).log10()
}

#[test]
fn gain_dc_and_latency_are_undone_and_speech_band_recovers_above_60_db() {
    let link = transmit(1.0, None);
    for (spec, offset) in [
        ("none", 0),
        ("gain:0.7;dc:0.05;delay:123", 5_432),
        ("gain:sync=1.05,masked=0.45;dc:sync=-0.02,masked=0.1", 77),
    ] {
        // A -120 dBFS floor: at -80 dBFS the floor alone caps the SNR near
        // 43 dB (the message sits about 40 dB below the masked channel).
        let captured = path(&link.device, spec, offset, 1e-6);
        let (dec, frames) = receive(&captured).unwrap_or_else(|e| panic!("{spec}: {e}"));
        let (h, scale) = dec.header().expect("header").clone();
        assert_eq!(h, link.header, "{spec}");
        assert_eq!(scale, link.scale, "{spec}");
        let lock = dec.lock().unwrap();
        let want_at =
            offset as u64 + (0.3 * FS as f64) as u64 + if spec.contains("delay") { 123 } else { 0 };
        assert_eq!(lock.preamble_at, want_at, "{spec}");
        let rec = unmask(&h, &frames);
        let m = &link.msg;
        assert_eq!(rec.len(), m.len());
        let snr = snr_db(m, &rec);
        eprintln!("{spec}: fits {:?}, SNR {snr:.1} dB", lock.fits);
        assert!(snr >= 60.0, "{spec}: SNR {snr:.1} dB");
    }
}

#[test]
fn text_comes_back_with_no_bit_errors_through_gain_and_offset() {
    let text = "Fourier was wrong about the weather.".as_bytes();
    let link = transmit(0.0, Some(text));
    let captured = path(&link.device, "gain:0.5;dc:-0.03;delay:1000", 20_000, 1e-4);
    let (dec, frames) = receive(&captured).unwrap();
    let h = dec.header().unwrap().0.clone();
    let rec = unmask(&h, &frames);
    let d = chaomask_core::text::demodulate(&rec, 64).unwrap();
    assert!(d.crc_ok);
    assert_eq!(d.payload, text);
    let want = chaomask_core::text::frame_bytes(text).unwrap();
    assert_eq!(chaomask_core::metrics::bit_errors(&d.raw, &want), 0);
}

#[test]
fn polarity_inversion_is_undone() {
    let link = transmit(0.5, None);
    let captured: Vec<f32> = path(&link.device, "dc:0.01", 999, 1e-6)
        .iter()
        .map(|v| -v)
        .collect();
    let (dec, frames) = receive(&captured).unwrap();
    let lock = dec.lock().unwrap();
    assert!(lock.fits[0].gain < -0.99 && lock.fits[1].gain < -0.99);
    let rec = unmask(&dec.header().unwrap().0.clone(), &frames);
    assert!(snr_db(&link.msg, &rec) >= 60.0);
}

#[test]
fn silence_is_reported_as_silence_and_noise_as_no_preamble() {
    let silent = vec![0.0f32; 2 * FS as usize];
    let (dec, frames) = receive(&silent).unwrap();
    assert!(frames.is_empty() && !dec.found());
    let e = dec.not_found(std::time::Duration::from_secs(1)).to_string();
    assert!(e.contains("silent") && e.contains("dBFS"), "{e}");

    let hum: Vec<f32> = (0..2 * FS as usize)
        .map(|i| 0.2 * (i as f32 * 0.01).sin())
        .collect();
    let (dec, _) = receive(&hum).unwrap();
    assert!(!dec.found());
    let e = dec.not_found(std::time::Duration::from_secs(1)).to_string();
    assert!(e.contains("no chaomask preamble"), "{e}");
}

#[test]
fn clipping_input_is_refused_with_a_clear_error() {
    let link = transmit(0.5, None);
    // A hot capture gain: the preamble (0.5 FS) reaches 1.0.
    let captured: Vec<f32> = path(&link.device, "gain:2.5", 100, 0.0)
        .iter()
        .map(|v| v.clamp(-1.0, 1.0))
        .collect();
    let e = receive(&captured)
        .err()
        .expect("clipping must fail")
        .to_string();
    assert!(e.contains("clips") && e.contains("volume"), "{e}");
}

#[test]
fn a_stream_that_goes_silent_mid_payload_is_an_error() {
    let link = transmit(2.0, None);
    let mut captured = path(&link.device, "none", 0, 0.0);
    // The transmitter stops 1 s into the lead-in.
    let cut = 2 * ((0.3 + 1.2) * FS as f64) as usize;
    for v in &mut captured[cut..] {
        *v = 0.0;
    }
    let e = receive(&captured).err().expect("must fail").to_string();
    assert!(e.contains("silent") && e.contains("payload"), "{e}");
}

#[test]
fn meter_reports_dbfs() {
    let mut m = chaomask_channel::LevelMeter::new(FS);
    let mut got = Vec::new();
    let x: Vec<f32> = (0..FS as usize / 5)
        .flat_map(|i| {
            let s = 0.5 * (i as f32 * 0.05).sin();
            [s, 1.0]
        })
        .collect();
    m.push(&x, |l| got.push(l));
    assert_eq!(got.len(), 2);
    assert!((Levels::dbfs(got[0].peak[0]) + 6.02).abs() < 0.1);
    assert!((Levels::dbfs(got[0].rms[0]) + 9.03).abs() < 0.1);
    assert_eq!(got[0].clipped, (FS / 10) as u64);
    assert!(got[0].meter_line().contains("CLIP"));
}
