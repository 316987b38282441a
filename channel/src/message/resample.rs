//! Changing the message's sample rate: [`Resampler`], a streaming,
//! delay-compensated fixed-ratio converter over rubato's FFT resampler, and
//! [`resample_all`] for a whole signal.

use rubato::audioadapter_buffers::direct::InterleavedSlice;
use rubato::{Fft, FixedSync, Indexing, Resampler as _};

use super::{MAX_RESAMPLE_FACTOR, MAX_RESAMPLE_TERM, MAX_SAMPLE_RATE, resample_factor_ok};
use crate::error::ChannelError;

/// Input frames the [`Resampler`] hands rubato at a time (at least).
const CHUNK_FRAMES: usize = 1024;

/// Largest magnitude handed to rubato. A NaN, an infinity or a value near
/// `f64::MAX` turns the FFT's spectrum to NaN, and rubato then panics in
/// its inverse FFT ("Imaginary part of first value was non-zero"; found by
/// the receive_path fuzz target with a damaged f32 transmission file). So
/// NaN goes in as 0 and anything else is clamped to this, as the message
/// writer does to [-1, 1]: far beyond any audio, however wrong a
/// reception, and far from overflow in a block's sums.
const MAX_INPUT_MAGNITUDE: f64 = 1e100;

/// Streaming fixed-ratio resampler (rubato), mono f64, for simulation-rate
/// changes. Output is aligned (the resampler's delay is trimmed) and, after
/// `finish`, has exactly round(n_in * to / from) samples in total.
///
/// It is rubato's synchronous FFT resampler (exact rational ratio,
/// BlackmanHarris2 anti-aliasing window) fed in fixed chunks of about 1024
/// input frames, so the output does not depend on how the input is split
/// across `process` calls. Equal rates pass samples through untouched;
/// otherwise NaN is taken as 0 and magnitudes are clamped to 1e100, which
/// rubato's FFT cannot take. After `finish` it is ready for a new stream.
#[derive(Debug)]
pub struct Resampler {
    from_hz: u32,
    to_hz: u32,
    /// `None` when the rates are equal.
    fft: Option<Box<Fft<f64>>>,
    chunk_in: usize,
    /// Input not yet handed to rubato (less than `chunk_in` between calls).
    pending: Vec<f64>,
    /// One chunk of rubato output.
    scratch: Vec<f64>,
    /// Output frames still to drop at the start (the resampler's delay).
    to_trim: usize,
    n_in: u64,
    n_out: u64,
}

impl Resampler {
    /// A resampler from `from_hz` to `to_hz`, both in 1..=[`MAX_SAMPLE_RATE`],
    /// whose reduced ratio has terms of at most [`MAX_RESAMPLE_TERM`].
    pub fn new(from_hz: u32, to_hz: u32) -> Result<Resampler, ChannelError> {
        let err = |why: String| resample_error(from_hz, to_hz, why);
        for hz in [from_hz, to_hz] {
            if hz == 0 || hz > MAX_SAMPLE_RATE {
                return Err(err(format!("{hz} Hz is outside 1..={MAX_SAMPLE_RATE} Hz")));
            }
        }
        if !resample_factor_ok(from_hz, to_hz) {
            return Err(err(format!(
                "the rates differ by more than {MAX_RESAMPLE_FACTOR} times (resample the message to within that of the simulation rate first)"
            )));
        }
        let g = gcd(from_hz, to_hz);
        let (a, b) = (from_hz / g, to_hz / g);
        if a.max(b) > MAX_RESAMPLE_TERM {
            return Err(err(format!(
                "the reduced ratio {a}:{b} needs FFT blocks of {} frames (limit {MAX_RESAMPLE_TERM}); \
                 choose rates with a larger common divisor",
                a.max(b)
            )));
        }
        let mut r = Resampler {
            from_hz,
            to_hz,
            fft: None,
            chunk_in: 0,
            pending: Vec::new(),
            scratch: Vec::new(),
            to_trim: 0,
            n_in: 0,
            n_out: 0,
        };
        if from_hz != to_hz {
            let fft = aligned_fft(from_hz, to_hz).map_err(err)?;
            r.chunk_in = fft.input_frames_next();
            r.scratch = vec![0.0; fft.output_frames_max()];
            r.pending.reserve(r.chunk_in);
            r.to_trim = fft.output_delay();
            r.fft = Some(Box::new(fft));
        }
        Ok(r)
    }

    /// Resamples `input`, appending what is ready to `out`.
    pub fn process(&mut self, input: &[f64], out: &mut Vec<f64>) -> Result<(), ChannelError> {
        self.n_in += input.len() as u64;
        let Some(fft) = self.fft.as_deref_mut() else {
            out.extend_from_slice(input);
            self.n_out += input.len() as u64;
            return Ok(());
        };
        self.pending.extend(input.iter().map(|&x| {
            if x.is_nan() {
                0.0
            } else {
                x.clamp(-MAX_INPUT_MAGNITUDE, MAX_INPUT_MAGNITUDE)
            }
        }));
        let mut off = 0;
        while self.pending.len() - off >= self.chunk_in {
            let n = step(fft, &self.pending, off, None, &mut self.scratch)
                .map_err(|why| resample_error(self.from_hz, self.to_hz, why))?;
            emit(
                &self.scratch[..n],
                &mut self.to_trim,
                &mut self.n_out,
                u64::MAX,
                out,
            );
            off += self.chunk_in;
        }
        self.pending.drain(..off);
        Ok(())
    }

    /// Flushes the tail, so that the stream's output totals exactly
    /// `round(n_in * to / from)` samples, and resets for a new stream.
    pub fn finish(&mut self, out: &mut Vec<f64>) -> Result<(), ChannelError> {
        let target = expected_len(self.n_in, self.from_hz, self.to_hz);
        if let Some(fft) = self.fft.as_deref_mut() {
            // The last partial chunk (rubato pads it with silence), then
            // silence until the delayed tail is out.
            let mut partial = self.pending.len();
            while self.n_out < target {
                let n = step(fft, &self.pending, 0, Some(partial), &mut self.scratch)
                    .map_err(|why| resample_error(self.from_hz, self.to_hz, why))?;
                emit(
                    &self.scratch[..n],
                    &mut self.to_trim,
                    &mut self.n_out,
                    target,
                    out,
                );
                self.pending.clear();
                partial = 0;
            }
            fft.reset();
            self.to_trim = fft.output_delay();
        }
        debug_assert_eq!(self.n_out, target);
        self.pending.clear();
        self.n_in = 0;
        self.n_out = 0;
        Ok(())
    }
}

/// rubato's FFT resampler for `from_hz -> to_hz` (unequal, validated), with
/// a block whose delay is a whole number of output frames.
///
/// The block is a whole number of `from/gcd`-frame units and the true delay
/// is floor(block / 2) input frames, which equals the integer
/// `output_delay()` = block_out / 2 output frames only when the block holds
/// an even number of units (44.1 -> 48 kHz with rubato's default 7 units of
/// 147 frames comes out 0.54 output frames early). So ask for an even count,
/// of about [`CHUNK_FRAMES`] input frames in all.
pub(super) fn aligned_fft(from_hz: u32, to_hz: u32) -> Result<Fft<f64>, String> {
    let unit = (from_hz / gcd(from_hz, to_hz)) as usize;
    let block = 2 * CHUNK_FRAMES.div_ceil(2 * unit) * unit;
    let fft = Fft::<f64>::new(from_hz as usize, to_hz as usize, block, 1, FixedSync::Both)
        .map_err(|e| e.to_string())?;
    if fft.fft_size_in() != block {
        return Err(format!(
            "rubato chose an FFT block of {} frames instead of {block}",
            fft.fft_size_in()
        ));
    }
    Ok(fft)
}

fn resample_error(from_hz: u32, to_hz: u32, why: String) -> ChannelError {
    ChannelError::Resample {
        from_hz,
        to_hz,
        why,
    }
}

/// Resamples a whole signal (see [`Resampler`]).
pub fn resample_all(x: &[f64], from_hz: u32, to_hz: u32) -> Result<Vec<f64>, ChannelError> {
    let mut r = Resampler::new(from_hz, to_hz)?;
    let mut out = Vec::with_capacity(
        usize::try_from(expected_len(x.len() as u64, from_hz, to_hz)).unwrap_or(0),
    );
    r.process(x, &mut out)?;
    r.finish(&mut out)?;
    Ok(out)
}

/// `round(n * to / from)`, halves up, without overflow.
pub(super) fn expected_len(n: u64, from_hz: u32, to_hz: u32) -> u64 {
    let (n, from, to) = (u128::from(n), u128::from(from_hz), u128::from(to_hz));
    ((2 * n * to + from) / (2 * from)) as u64
}

/// One rubato chunk from `input[off..]` (or `partial` frames of it, padded
/// with silence) into `scratch`; returns the output frames.
fn step(
    fft: &mut Fft<f64>,
    input: &[f64],
    off: usize,
    partial: Option<usize>,
    scratch: &mut [f64],
) -> Result<usize, String> {
    let frames_in = input.len();
    let frames_out = scratch.len();
    let buf_in = InterleavedSlice::new(input, 1, frames_in).map_err(|e| e.to_string())?;
    let mut buf_out =
        InterleavedSlice::new_mut(scratch, 1, frames_out).map_err(|e| e.to_string())?;
    let mut idx = Indexing::new().input_offset(off);
    if let Some(p) = partial {
        idx = idx.partial_len(p);
    }
    let (_, n) = fft
        .process_into_buffer(&buf_in, &mut buf_out, Some(&idx))
        .map_err(|e| e.to_string())?;
    Ok(n)
}

/// Appends `chunk` to `out` after dropping the first `to_trim` frames, up to
/// a total of `limit` emitted frames.
fn emit(chunk: &[f64], to_trim: &mut usize, n_out: &mut u64, limit: u64, out: &mut Vec<f64>) {
    let skip = (*to_trim).min(chunk.len());
    *to_trim -= skip;
    let room = usize::try_from(limit - *n_out).unwrap_or(usize::MAX);
    let take = (chunk.len() - skip).min(room);
    out.extend_from_slice(&chunk[skip..skip + take]);
    *n_out += take as u64;
}

fn gcd(mut a: u32, mut b: u32) -> u32 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}
