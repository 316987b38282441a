//! The page model and its template: what `index.html` shows, as plain
//! data, rendered by minijinja with HTML auto-escaping (the template is
//! named `index.html`, so every value is escaped; no value is marked
//! safe). Everything the page refers to is a file beside it, by a
//! relative name: it needs no network to open.

use anyhow::{Context, Result};
use minijinja::Environment;
use minijinja::value::{Serde, Value};
use serde::Serialize;

const TEMPLATE: &str = include_str!("index.html");

/// One row of the settings or key table.
#[derive(Serialize, Clone, Debug)]
pub(super) struct Setting {
    pub(super) name: String,
    pub(super) value: String,
}

pub(super) fn setting(name: &str, value: impl std::fmt::Display) -> Setting {
    Setting {
        name: name.into(),
        value: value.to_string(),
    }
}

/// One row of the metrics table.
#[derive(Serialize, Clone, Debug, Default)]
pub(super) struct MetricRow {
    pub(super) name: String,
    pub(super) needs_key: bool,
    pub(super) status: String,
    pub(super) snr_db: String,
    pub(super) seg_snr_db: String,
    pub(super) correlation: String,
    pub(super) bit_errors: String,
    pub(super) notes: String,
}

/// One signal: its player (when it is sound) and its spectrogram.
#[derive(Serialize, Clone, Debug)]
pub(super) struct Signal {
    /// Element id (stable: the test looks players up by it).
    pub(super) id: String,
    pub(super) label: String,
    /// WAV beside the page, if any.
    pub(super) audio: Option<String>,
    /// Its length in seconds, from the samples written.
    pub(super) duration_s: f64,
    pub(super) sample_rate: u32,
    pub(super) spectrogram: Option<String>,
    pub(super) note: String,
}

#[derive(Serialize, Clone, Debug)]
pub(super) struct Figure {
    pub(super) src: String,
    pub(super) alt: String,
    pub(super) caption: String,
}

#[derive(Serialize, Clone, Debug)]
pub(super) struct Page {
    pub(super) title: String,
    pub(super) transmission: String,
    pub(super) kind: String,
    pub(super) settings: Vec<Setting>,
    /// The key's values, only when asked (`--show-key`).
    pub(super) key: Option<Vec<Setting>>,
    pub(super) metrics: Vec<MetricRow>,
    pub(super) signals: Vec<Signal>,
    pub(super) figures: Vec<Figure>,
    /// Text transmissions: what the receiver decoded (cut to a page).
    pub(super) recovered_text: Option<String>,
    pub(super) recovered_text_cut: bool,
    pub(super) files: Vec<String>,
    pub(super) range_db: f64,
}

/// `index.html` for `page`.
pub(super) fn render(page: &Page) -> Result<String> {
    let mut env = Environment::new();
    env.add_template("index.html", TEMPLATE)
        .context("the report template")?;
    env.get_template("index.html")?
        .render(Value::from(Serde(page)))
        .context("rendering the report page")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn page() -> Page {
        Page {
            title: "t <b>".into(),
            transmission: "a&b.wav".into(),
            kind: "audio".into(),
            settings: vec![setting("preset", "default")],
            key: None,
            metrics: vec![MetricRow {
                name: "<script>alert(1)</script>".into(),
                ..MetricRow::default()
            }],
            signals: vec![Signal {
                id: "original".into(),
                label: "original".into(),
                audio: Some("original.wav".into()),
                duration_s: 1.5,
                sample_rate: 16000,
                spectrogram: Some("spectrogram-original.png".into()),
                note: String::new(),
            }],
            figures: vec![],
            recovered_text: Some("x < y".into()),
            recovered_text_cut: false,
            files: vec!["metrics.csv".into()],
            range_db: 90.0,
        }
    }

    #[test]
    fn values_are_escaped_and_nothing_is_fetched_from_the_network() {
        let html = render(&page()).unwrap();
        assert!(!html.contains("<script>alert"), "{html}");
        // minijinja escapes `/` too (`&#x2f;`).
        assert!(html.contains("&lt;script&gt;alert(1)&lt;"), "{html}");
        assert!(html.contains("a&amp;b.wav"));
        assert!(html.contains("x &lt; y"));
        assert!(html.contains(r#"src="original.wav""#));
        assert!(html.contains(r#"data-duration="1.5""#));
        for remote in ["http://", "https://", "//cdn", "@import"] {
            assert!(!html.contains(remote), "{remote} in the page");
        }
    }

    #[test]
    fn the_key_table_appears_only_when_given() {
        let mut p = page();
        assert!(!render(&p).unwrap().contains("id=\"key-values\""));
        p.key = Some(vec![setting("c", -0.58313)]);
        let html = render(&p).unwrap();
        assert!(html.contains("id=\"key-values\"") && html.contains("-0.58313"));
    }
}
