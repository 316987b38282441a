//! Oscillator parameters: the general two-piece affine jerk system, its
//! presets, the paper's circuit mapping, and the TOML key file.
//!
//! One type, [`Params`], comes from all three sources (preset name, circuit
//! component string, key file); the key file is the shared secret between
//! transmitter and receiver.

use serde::{Deserialize, Serialize};

use crate::error::CoreError;

/// `x''' = c x'' + b x' + f(x)` with
/// `f(x) = a_neg x + u_neg` for `x < 0` and `a_pos x + u_pos` for `x >= 0`.
///
/// The paper (eq. 2) is the case `a_pos = 0`, `a_neg = a`, `u_neg = u1`,
/// `u_pos = u0`. The two sides are the [`Mode`]s `A1` (`x < 0`) and `A0`
/// (`x >= 0`); [`Params::mode_system`] is the one constructor of a mode's
/// matrix.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Slope of `f` for `x < 0` (the paper's `a`).
    pub a_neg: f64,
    /// Offset of `f` for `x < 0` (the paper's `u1`).
    pub u_neg: f64,
    /// Slope of `f` for `x >= 0` (0 in the paper; 0 when a key file leaves it
    /// out).
    #[serde(default)]
    pub a_pos: f64,
    /// Offset of `f` for `x >= 0` (the paper's `u0`).
    pub u_pos: f64,
    /// Coefficient of x' in x'''.
    pub b: f64,
    /// Coefficient of x'' in x'''.
    pub c: f64,
}

/// The two affine pieces of the nonlinearity, in the paper's names: `A0`
/// is the `x1 >= 0` side (slope `a_pos`, offset `u_pos`, the paper's modes
/// I and II), `A1` the `x1 < 0` side (`a_neg`, `u_neg`; modes III and IV).
/// This is the one mode vocabulary of the crate; arrays indexed by mode
/// use [`Mode::bit`] (the sign bit: 1 on the `x1 >= 0` side), as the
/// exact flow's mode bits do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Mode {
    /// The `x1 >= 0` side: slope `a_pos`, offset `u_pos`.
    A0,
    /// The `x1 < 0` side: slope `a_neg`, offset `u_neg`.
    A1,
}

impl Mode {
    /// Both modes, in the paper's order (A0 first).
    pub const BOTH: [Mode; 2] = [Mode::A0, Mode::A1];

    /// The mode `x1` lies in (`x1 = 0` is A0, as `f(0) = u_pos`).
    #[inline(always)]
    pub fn of(x1: f64) -> Mode {
        if x1 < 0.0 { Mode::A1 } else { Mode::A0 }
    }

    /// The sign bit: 1 for A0 (`x1 >= 0`), 0 for A1.
    #[inline(always)]
    pub fn bit(self) -> usize {
        match self {
            Mode::A0 => 1,
            Mode::A1 => 0,
        }
    }

    /// The mode whose [`Mode::bit`] is `bit & 1`.
    #[inline(always)]
    pub fn from_bit(bit: usize) -> Mode {
        if bit & 1 == 1 { Mode::A0 } else { Mode::A1 }
    }

    /// The slope of `f` in this mode.
    #[inline(always)]
    pub fn slope(self, p: &Params) -> f64 {
        match self {
            Mode::A0 => p.a_pos,
            Mode::A1 => p.a_neg,
        }
    }

    /// The offset of `f` in this mode.
    #[inline(always)]
    pub fn offset(self, p: &Params) -> f64 {
        match self {
            Mode::A0 => p.u_pos,
            Mode::A1 => p.u_neg,
        }
    }

    /// The mode's name with the paper's modes it covers, for printing.
    pub fn label(self) -> &'static str {
        match self {
            Mode::A0 => "A0 (modes I, II)",
            Mode::A1 => "A1 (modes III, IV)",
        }
    }
}

/// Names accepted by [`Params::preset`].
pub const PRESETS: &[&str] = &["default", "paper", "linz-sprott"];

impl Params {
    /// Mode `m`'s affine system `x' = A x + d`: `A = [[0, 1, 0], [0, 0, 1],
    /// [slope, b, c]]`, `d = (0, 0, offset)`. Every matrix of the crate
    /// (the exact flow, the propagator, the designs) is built from it.
    pub fn mode_system(&self, m: Mode) -> (nalgebra::Matrix3<f64>, nalgebra::Vector3<f64>) {
        (
            nalgebra::Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, m.slope(self), self.b, self.c),
            nalgebra::Vector3::new(0.0, 0.0, m.offset(self)),
        )
    }

    /// The default key: the paper's circuit with one component changed,
    /// Rv = 80.6 kOhm (E96) instead of 71.1 kOhm, so c = -R/Rv =
    /// -47/80.6 = -0.58313 (a = -5.8, u = +-0.7 as in the paper). The
    /// paper's own point lies in a period-4 window of the ideal model; this
    /// one is chaotic from every start tried (largest exponent median
    /// 0.0687, quartiles 0.0650-0.0725 per time unit over 20 seeded starts,
    /// `chaomask orbit --starts 20`).
    pub const DEFAULT: Params = Params {
        a_neg: -5.8,
        u_neg: 0.7,
        a_pos: 0.0,
        u_pos: -0.7,
        b: -1.0,
        c: -47.0 / 80.6,
    };

    /// Section VI of the paper: a = -5.8, b = -1, c = -0.66, u1 = 0.7, u0 = -0.7.
    pub const PAPER: Params = Params {
        a_neg: -5.8,
        u_neg: 0.7,
        a_pos: 0.0,
        u_pos: -0.7,
        b: -1.0,
        c: -0.66,
    };

    /// Linz & Sprott's jerk `x''' = -0.6 x'' - x' + |x| - 1` (continuous f).
    pub const LINZ_SPROTT: Params = Params {
        a_neg: -1.0,
        u_neg: -1.0,
        a_pos: 1.0,
        u_pos: -1.0,
        b: -1.0,
        c: -0.6,
    };

    /// The preset of that name (one of [`PRESETS`]; `linz_sprott` and
    /// `linzsprott` are accepted too).
    pub fn preset(name: &str) -> Result<Params, CoreError> {
        match name {
            "default" => Ok(Self::DEFAULT),
            "paper" => Ok(Self::PAPER),
            "linz-sprott" | "linz_sprott" | "linzsprott" => Ok(Self::LINZ_SPROTT),
            other => Err(CoreError::UnknownPreset {
                name: other.to_string(),
                known: PRESETS.join(", "),
            }),
        }
    }

    /// The nonlinearity f(x).
    #[inline(always)]
    pub fn f(&self, x: f64) -> f64 {
        if x < 0.0 {
            self.a_neg * x + self.u_neg
        } else {
            self.a_pos * x + self.u_pos
        }
    }

    /// Every field finite, else an error naming the field.
    pub fn validate(&self) -> Result<(), CoreError> {
        for (name, v) in [
            ("a_neg", self.a_neg),
            ("u_neg", self.u_neg),
            ("a_pos", self.a_pos),
            ("u_pos", self.u_pos),
            ("b", self.b),
            ("c", self.c),
        ] {
            if !v.is_finite() {
                return Err(CoreError::NonFinite {
                    what: format!("parameter {name}"),
                    value: v,
                });
            }
        }
        Ok(())
    }

    /// The same parameters with one named field changed by a relative amount
    /// (`rel = 0.01` is +1 %). Used for key-sensitivity experiments.
    pub fn perturbed(&self, field: &str, rel: f64) -> Result<Params, CoreError> {
        let mut p = *self;
        let slot = match field {
            "a" | "a_neg" => &mut p.a_neg,
            "a_pos" => &mut p.a_pos,
            "b" => &mut p.b,
            "c" => &mut p.c,
            "u1" | "u_neg" => &mut p.u_neg,
            "u0" | "u_pos" => &mut p.u_pos,
            other => {
                return Err(CoreError::UnknownParameter {
                    name: other.to_string(),
                });
            }
        };
        *slot *= 1.0 + rel;
        Ok(p)
    }
}

/// The paper's op-amp circuit (eq. 10-12): component values in ohms, farads
/// and volts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Circuit {
    /// R, in ohms: with C, the time unit RC, and c = -R/Rv.
    pub r: f64,
    /// C, in farads.
    pub c: f64,
    /// Rv, in ohms: sets c = -R/Rv.
    pub rv: f64,
    /// R1, in ohms: with R2, a = -R2/R1.
    pub r1: f64,
    /// R2, in ohms.
    pub r2: f64,
    /// Diode forward drop (V).
    pub vd: f64,
}

impl Circuit {
    /// R = 47k, C = 0.1n, Rv = 71.1k, R1 = 10k, R2 = 58k, Vd = 0.7.
    pub const PAPER: Circuit = Circuit {
        r: 47e3,
        c: 0.1e-9,
        rv: 71.1e3,
        r1: 10e3,
        r2: 58e3,
        vd: 0.7,
    };

    /// Parse `R=47k,C=0.1n,Rv=71.1k,R1=10k,R2=58k[,Vd=0.7]`; fields not
    /// given keep the paper's values.
    pub fn parse(s: &str) -> Result<Circuit, CoreError> {
        let mut c = Circuit::PAPER;
        let bad = |why: String| CoreError::BadCircuit {
            input: s.to_string(),
            why,
        };
        let mut seen: Vec<(&str, &str)> = Vec::new();
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| bad(format!("`{part}` is not NAME=VALUE")))?;
            let value = parse_engineering(v.trim()).map_err(|why| bad(format!("{k}: {why}")))?;
            let (name, slot) = match k.trim() {
                "R" | "r" => ("R", &mut c.r),
                "C" | "c" => ("C", &mut c.c),
                "Rv" | "RV" | "rv" => ("Rv", &mut c.rv),
                "R1" | "r1" => ("R1", &mut c.r1),
                "R2" | "r2" => ("R2", &mut c.r2),
                "Vd" | "VD" | "vd" => ("Vd", &mut c.vd),
                other => {
                    return Err(bad(format!(
                        "unknown component `{other}` (known: R, C, Rv, R1, R2, Vd)"
                    )));
                }
            };
            if let Some((_, first)) = seen.iter().find(|(n, _)| *n == name) {
                return Err(bad(format!(
                    "{name} is given twice ({name}={first} and {name}={}): give each component once",
                    v.trim()
                )));
            }
            seen.push((name, v.trim()));
            *slot = value;
        }
        for (name, v) in [
            ("R", c.r),
            ("C", c.c),
            ("Rv", c.rv),
            ("R1", c.r1),
            ("R2", c.r2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(format!("{name} = {v} must be positive and finite")));
            }
        }
        if !c.vd.is_finite() {
            return Err(bad(format!("Vd = {} must be finite", c.vd)));
        }
        Ok(c)
    }

    /// Time scaled as t = RC * T gives c = -R/Rv, b = -1, a = -R2/R1,
    /// u1 = Vd, u0 = -Vd (eq. 11-12).
    pub fn params(&self) -> Params {
        Params {
            a_neg: -self.r2 / self.r1,
            u_neg: self.vd,
            a_pos: 0.0,
            u_pos: -self.vd,
            b: -1.0,
            c: -self.r / self.rv,
        }
    }

    /// The time unit RC in seconds.
    pub fn time_unit_s(&self) -> f64 {
        self.r * self.c
    }

    /// Controller resistor Ri for a gain beta = -R/Ri.
    pub fn ri_for_beta(&self, beta: f64) -> f64 {
        -self.r / beta
    }
}

/// Parse a number with an optional engineering suffix: `47k`, `0.1n`, `4u7`
/// is not accepted (use `4.7u`). Suffixes: f p n u µ m k M G. A trailing unit
/// letter (Ω, ohm, F, V) is ignored.
pub fn parse_engineering(s: &str) -> Result<f64, String> {
    let mut t = s.trim();
    for unit in ["ohm", "Ohm", "Ω", "F", "V"] {
        if let Some(rest) = t.strip_suffix(unit) {
            t = rest;
            break;
        }
    }
    if t.is_empty() {
        return Err(format!("`{s}` is not a number"));
    }
    let last = t.chars().last().unwrap_or('0');
    let (num, mult) = match last {
        'f' => (&t[..t.len() - 1], 1e-15),
        'p' => (&t[..t.len() - 1], 1e-12),
        'n' => (&t[..t.len() - 1], 1e-9),
        'u' => (&t[..t.len() - 1], 1e-6),
        'µ' => (&t[..t.len() - 'µ'.len_utf8()], 1e-6),
        'm' => (&t[..t.len() - 1], 1e-3),
        'k' | 'K' => (&t[..t.len() - 1], 1e3),
        'M' => (&t[..t.len() - 1], 1e6),
        'G' => (&t[..t.len() - 1], 1e9),
        _ => (t, 1.0),
    };
    let v: f64 = num
        .parse()
        .map_err(|_| format!("`{s}` is not a number with an optional suffix (f p n u m k M G)"))?;
    let v = v * mult;
    if !v.is_finite() {
        return Err(format!("`{s}` is not finite"));
    }
    Ok(v)
}

/// The shared secret: the oscillator's parameters and, optionally, the
/// transmitter's initial state. Stored as TOML:
///
/// ```toml
/// # optional, and before the table (a key after `[params]` is in it)
/// initial = [0.1, 0.0, 0.0]
/// [params]
/// a_neg = -5.8
/// u_neg = 0.7
/// a_pos = 0.0
/// u_pos = -0.7
/// b = -1.0
/// c = -0.66
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Key {
    /// The oscillator's parameters (the `[params]` table).
    pub params: Params,
    /// The transmitter's initial state (x1, x2, x3), if the key sets one.
    #[serde(default)]
    pub initial: Option<[f64; 3]>,
    /// The frequency of x2 (cycles per time unit) the link places at its
    /// carrier; default x2's RMS frequency `sqrt(-b) / (2 pi)`
    /// ([`crate::link::rms_frequency`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub carrier_nu: Option<f64>,
}

impl Key {
    /// Parses and checks a key file: finite parameters and initial state,
    /// `carrier_nu` in (0, 1) cycles per time unit.
    pub fn from_toml_str(s: &str) -> Result<Key, CoreError> {
        let key: Key = toml::from_str(s).map_err(|e| CoreError::BadKey {
            why: e.message().to_string(),
        })?;
        key.params.validate()?;
        if let Some(x0) = key.initial
            && x0.iter().any(|v| !v.is_finite())
        {
            return Err(CoreError::BadKey {
                why: format!("initial state {x0:?} is not finite"),
            });
        }
        if let Some(nu) = key.carrier_nu
            && !(nu.is_finite() && nu > 0.0 && nu < 1.0)
        {
            return Err(CoreError::BadKey {
                why: format!("carrier_nu = {nu} must be in (0, 1) cycles per time unit"),
            });
        }
        Ok(key)
    }

    /// The key as TOML, as [`Key::from_toml_str`] reads it.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a Key always serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circuit_maps_to_paper_params() {
        let p = Circuit::parse("R=47k,C=0.1n,Rv=71.1k,R1=10k,R2=58k")
            .unwrap()
            .params();
        assert!((p.a_neg + 5.8).abs() < 1e-12);
        assert!((p.c + 47.0 / 71.1).abs() < 1e-12);
        assert!((p.c + 0.66).abs() < 2e-3);
        assert_eq!(p.b, -1.0);
        assert_eq!(p.u_neg, 0.7);
        assert_eq!(p.u_pos, -0.7);
        let rc = Circuit::PAPER.time_unit_s();
        assert!((rc - 4.7e-6).abs() < 1e-15);
        // beta = -R/Ri: Ri = 5k gives -9.4 (the paper's experiment).
        assert!((Circuit::PAPER.ri_for_beta(-9.4) - 5e3).abs() < 1e-6);
    }

    #[test]
    fn engineering_suffixes() {
        assert_eq!(parse_engineering("47k").unwrap(), 47e3);
        assert!((parse_engineering("0.1n").unwrap() - 1e-10).abs() < 1e-25);
        assert_eq!(parse_engineering("2.2M").unwrap(), 2.2e6);
        assert_eq!(parse_engineering("10kOhm").unwrap(), 10e3);
        assert!(parse_engineering("4x").is_err());
        assert!(parse_engineering("").is_err());
        assert!(parse_engineering("1e400").is_err());
    }

    #[test]
    fn bad_circuit_strings_name_the_problem() {
        let e = Circuit::parse("R=47k,Q=3").unwrap_err().to_string();
        assert!(e.contains("Q"), "{e}");
        let e = Circuit::parse("R=-5").unwrap_err().to_string();
        assert!(e.contains("R = -5"), "{e}");
        let e = Circuit::parse("R47k").unwrap_err().to_string();
        assert!(e.contains("R47k"), "{e}");
        // Given twice: refused, not last-wins.
        let e = Circuit::parse("R=47k,r=48k").unwrap_err().to_string();
        assert!(e.contains("R is given twice") && e.contains("48k"), "{e}");
    }

    #[test]
    fn key_round_trips_and_rejects_garbage() {
        let k = Key {
            params: Params::PAPER,
            initial: Some([0.1, 0.2, 0.3]),
            carrier_nu: None,
        };
        let s = k.to_toml_string();
        assert_eq!(Key::from_toml_str(&s).unwrap(), k);
        let timed = Key {
            carrier_nu: Some(0.154),
            ..k.clone()
        };
        let s = timed.to_toml_string();
        assert!(s.contains("carrier_nu"), "{s}");
        assert_eq!(Key::from_toml_str(&s).unwrap(), timed);
        let e = Key::from_toml_str(&s.replace("0.154", "-2"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("carrier_nu = -2"), "{e}");
        assert!(Key::from_toml_str("params = 3").is_err());
        let e = Key::from_toml_str("[params]\na_neg=-5.8\nu_neg=0.7\nu_pos=-0.7\nb=-1\nc=nan\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("c"), "{e}");
        // A typo is an error naming the field, not a silent a_pos = 0.
        let e = Key::from_toml_str(
            "[params]\na_neg=-5.8\nu_neg=0.7\na_pso=0.1\nu_pos=-0.7\nb=-1\nc=-0.6\n",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("a_pso"), "{e}");
        let e = Key::from_toml_str(&format!("{s}\nseed = 3\n")).unwrap_err();
        assert!(e.to_string().contains("seed"), "{e}");
    }

    #[test]
    fn unknown_preset_lists_known() {
        let e = Params::preset("lorenz").unwrap_err().to_string();
        assert!(e.contains("lorenz") && e.contains("paper"), "{e}");
    }
}
