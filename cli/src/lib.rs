//! chaomask-cli: command-line pieces shared by the `chaomask`,
//! `chaomask-tx` and `chaomask-rx` binaries: where the oscillator's
//! parameters come from (`--preset`, `--key` or `--circuit`), resolved once
//! into a [`Model`], the key's orbit check before a transmission, and small
//! flag validators. The bounded read of the key file lives here, so that
//! `chaomask-core` stays pure (no I/O, no clap, no anyhow).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;

use chaomask_core::orbit::{Classification, OrbitClass, SpectrumConfig, classify_flow};
use chaomask_core::{Circuit, Key, Params};

/// Maximum size of a key file (bytes), checked before reading it.
pub const MAX_KEY_BYTES: u64 = 64 * 1024;

#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// Parameter preset: default (the paper's circuit with Rv = 80.6k:
    /// chaotic) | paper (the paper's values: a period-4 cycle) | linz-sprott.
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// TOML key file with a params table (the shared secret); overrides --preset.
    #[arg(long, conflicts_with = "circuit")]
    pub key: Option<PathBuf>,
    /// Circuit component values, e.g. R=47k,C=0.1n,Rv=71.1k,R1=10k,R2=58k
    /// (missing ones keep the paper's); overrides --preset.
    #[arg(long)]
    pub circuit: Option<String>,
    /// Transmit even when the key's orbit is not chaotic (periodic,
    /// quasi-periodic, an equilibrium): the lab's comparisons with the
    /// paper's own values use it. Such a carrier hides nothing from a
    /// harmonic fit.
    #[arg(long)]
    pub allow_non_chaotic: bool,
}

#[derive(Clone, Debug)]
pub struct Model {
    pub params: Params,
    pub source: String,
    /// Seconds per dimensionless time unit (RC); the paper's circuit unless
    /// `--circuit` says otherwise.
    pub rc: f64,
    pub initial: Option<[f64; 3]>,
    /// The circuit the parameters came from (`--circuit`), if any.
    pub circuit: Option<Circuit>,
    pub allow_non_chaotic: bool,
}

impl ModelArgs {
    pub fn resolve(&self) -> Result<Model> {
        if let Some(path) = &self.key {
            let text = read_bounded(path, MAX_KEY_BYTES)?;
            let key = Key::from_toml_str(&text)
                .with_context(|| format!("key file {}", path.display()))?;
            return Ok(Model {
                params: key.params,
                source: format!("key file {}", path.display()),
                rc: Circuit::PAPER.time_unit_s(),
                initial: key.initial,
                circuit: None,
                allow_non_chaotic: self.allow_non_chaotic,
            });
        }
        if let Some(s) = &self.circuit {
            let c = Circuit::parse(s)?;
            let p = c.params();
            return Ok(Model {
                params: p,
                source: format!("circuit {s}"),
                rc: c.time_unit_s(),
                initial: None,
                circuit: Some(c),
                allow_non_chaotic: self.allow_non_chaotic,
            });
        }
        let p = Params::preset(&self.preset)?;
        Ok(Model {
            params: p,
            source: format!("preset {}", self.preset),
            rc: Circuit::PAPER.time_unit_s(),
            initial: None,
            circuit: None,
            allow_non_chaotic: self.allow_non_chaotic,
        })
    }
}

/// Read a small text file, refusing anything larger than `max` bytes.
pub fn read_bounded(path: &std::path::Path, max: u64) -> Result<String> {
    let meta =
        std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    if meta.len() > max {
        bail!(
            "{} is {} bytes; at most {max} are accepted",
            path.display(),
            meta.len()
        );
    }
    std::fs::read_to_string(path)
        .with_context(|| format!("cannot read {} as UTF-8 text", path.display()))
}

impl Model {
    pub fn describe(&self) -> String {
        let p = &self.params;
        format!(
            "{}: a_neg={} u_neg={} a_pos={} u_pos={} b={} c={}; time unit RC = {}",
            self.source,
            p.a_neg,
            p.u_neg,
            p.a_pos,
            p.u_pos,
            p.b,
            p.c,
            fmt_seconds(self.rc)
        )
    }

    /// Classify the key's orbit (exact flow with saltation, from the key's
    /// initial state or (0.1, 0, 0); transient 500, record 1000 time
    /// units). Unbounded is always an error. Any other non-chaotic class is
    /// an error when `transmits` (unless `--allow-non-chaotic`), else a
    /// warning on stderr.
    pub fn check_chaotic(&self, transmits: bool) -> Result<Classification> {
        let x0 = self.initial.unwrap_or([0.1, 0.0, 0.0]);
        let cfg = SpectrumConfig {
            duration: 1000.0,
            ..SpectrumConfig::default()
        };
        let c = classify_flow(&self.params, x0, &cfg)?;
        match c.class {
            OrbitClass::Chaotic => return Ok(c),
            OrbitClass::Unbounded => bail!(
                "{} has no bounded attractor from {x0:?}: {} (use other parameters)",
                self.source,
                c.why
            ),
            _ => {}
        }
        let period = match &c.periodic {
            Some(o) => format!(
                ", period {:.4} RC = {}",
                o.period,
                fmt_seconds(o.period * self.rc)
            ),
            None => String::new(),
        };
        let msg = format!(
            "{} is not chaotic: {}{period}. A non-chaotic carrier is a line spectrum (or a constant), which a harmonic fit of the public sync signal removes without the key (see `chaomask orbit`)",
            self.source,
            c.summary()
        );
        if transmits && !self.allow_non_chaotic {
            bail!(
                "{msg}; use a chaotic key (the default preset is one) or pass --allow-non-chaotic"
            );
        }
        eprintln!("warning: {msg}");
        Ok(c)
    }
}

/// `4.7 us`, `23.5 us`, `1.2 ms`, `3.0 s`.
pub fn fmt_seconds(s: f64) -> String {
    let a = s.abs();
    if !s.is_finite() {
        format!("{s}")
    } else if a >= 1.0 {
        format!("{s:.3} s")
    } else if a >= 1e-3 {
        format!("{:.3} ms", s * 1e3)
    } else if a >= 1e-6 {
        format!("{:.3} us", s * 1e6)
    } else {
        format!("{:.3} ns", s * 1e9)
    }
}

/// Parse `alpha=1,beta=-10,gamma=0` (any subset).
pub fn parse_gains(s: &str) -> Result<chaomask_core::Gains> {
    let mut g = chaomask_core::Gains::default();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let Some((k, v)) = part.split_once('=') else {
            bail!("bad gains `{s}`: `{part}` is not NAME=VALUE (names: alpha, beta, gamma)");
        };
        let v: f64 = v
            .trim()
            .parse()
            .map_err(|_| anyhow::anyhow!("bad gains `{s}`: `{v}` is not a number"))?;
        if !v.is_finite() {
            bail!("bad gains `{s}`: {k} = {v} is not finite");
        }
        match k.trim() {
            "alpha" => g.alpha = v,
            "beta" => g.beta = v,
            "gamma" => g.gamma = v,
            other => bail!("bad gains `{s}`: unknown gain `{other}` (names: alpha, beta, gamma)"),
        }
    }
    Ok(g)
}

/// A finite-number check for flags, naming the flag.
pub fn finite(name: &str, v: f64) -> Result<f64> {
    if !v.is_finite() {
        bail!("{name} = {v} is not a finite number");
    }
    Ok(v)
}
