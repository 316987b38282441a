//! The `lowpass` stage's filter: a 4th-order Butterworth low-pass built from
//! two RBJ biquads (see the module docs of `impair` for its response).

/// 4th-order Butterworth low-pass: two transposed direct-form II biquads.
#[derive(Debug, Clone)]
pub(super) struct Butterworth4 {
    sections: [Biquad; 2],
}

#[derive(Debug, Clone)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    s: [f64; 2],
}

impl Butterworth4 {
    pub(super) fn new(cutoff: f64, sample_rate: f64) -> Self {
        let w0 = 2.0 * std::f64::consts::PI * cutoff / sample_rate;
        let (sin, cos) = w0.sin_cos();
        let section = |q: f64| {
            // RBJ cookbook low-pass = bilinear transform of 1/(s² + s/Q + 1),
            // prewarped at w0.
            let alpha = sin / (2.0 * q);
            let a0 = 1.0 + alpha;
            let b1 = (1.0 - cos) / a0;
            Biquad {
                b: [b1 / 2.0, b1, b1 / 2.0],
                a: [-2.0 * cos / a0, (1.0 - alpha) / a0],
                s: [0.0; 2],
            }
        };
        let q = |k: f64| 1.0 / (2.0 * (k * std::f64::consts::PI / 8.0).cos());
        Butterworth4 {
            sections: [section(q(1.0)), section(q(3.0))],
        }
    }

    #[inline]
    pub(super) fn tick(&mut self, mut x: f64) -> f64 {
        for bq in &mut self.sections {
            let y = bq.b[0] * x + bq.s[0];
            bq.s[0] = bq.b[1] * x - bq.a[0] * y + bq.s[1];
            bq.s[1] = bq.b[2] * x - bq.a[1] * y;
            x = y;
        }
        x
    }
}
