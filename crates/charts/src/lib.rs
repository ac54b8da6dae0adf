//! # specula-charts — the charts of Specula, on any plotters backend
//!
//! One drawing code for every place a chart appears: the explorer draws into an HTML
//! canvas (`plotters-canvas`) and exports SVG, the CLI writes PNG and SVG. Each chart is a
//! function from a plain description to pixels on a [`DrawingArea`]:
//!
//! * [`draw_curves`] — curves against θr on a log (or linear) axis, optionally with a
//!   residual panel below (the paper's Figs. 1, 3–5; the explorer's views 1, 3, 4 and the
//!   parameter spectra, view 5);
//! * [`draw_map`] — a θr × λ map of log₁₀ BRDF with its colour bar (Fig. 2; view 2);
//! * [`draw_polar`] — the in-plane BRDF as a polar plot, radius in decades (view 6);
//! * [`draw_hemisphere`] — a hemisphere image (θr × φr at one θi) as a disc heatmap of
//!   BRDF or of a log residual, with its colour bar;
//! * [`draw_lobe`] — the same image as a 3-D lobe, turned by yaw and pitch.
//!
//! The hemisphere and lobe charts are drawn by their own functions, not through
//! [`Chart`] (whose variants the figure layer matches exhaustively).
//!
//! [`Chart`] is any of them as one value (or [`Panels`] of them under one title, with a
//! shared colour bar), drawn by [`draw_chart`]: what the figure layer (specula-figures)
//! builds and the callers draw on their backends.
//!
//! [`scenes`] builds those descriptions from a [`specula_data::Dataset`]: which curves,
//! labelled how, in which colour.
//!
//! Every chart returns [`Hover`] targets — each drawn point's backend pixel position and a
//! read-out text — so a page can show the value under the pointer without knowing the
//! chart's coordinates. A [`Theme`] carries the device-pixel scale (fonts and line widths
//! grow with it: crisp on high-DPI screens), the font family and the light or dark colours.
//!
//! Architecture invariant: drawing only. No I/O, no fitting, no knowledge of the canvas,
//! files or the web; the callers bring the backend.

mod chart;
mod curves;
pub mod hemisphere;
mod layout;
pub mod lobe;
mod map;
mod marks;
mod polar;
pub mod scenes;

pub use chart::{Chart, ColourBar, Panels, draw_chart};
pub use curves::{Axis, CurvesChart, data_range, draw_curves, draw_message};
pub use hemisphere::{DiscLayout, HemiMark, HemiScale, HemisphereChart, draw_hemisphere};
pub use lobe::{LobeChart, draw_lobe};
pub use map::{MapCell, MapChart, cell_edges, draw_colour_bar, draw_map, merge_runs};
pub use marks::XMark;
pub use polar::{PolarChart, draw_polar, polar_radius};

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Colours, fonts and the pixel scale of a chart.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Theme {
    /// Device pixels per CSS pixel (1 for files): sizes below are multiplied by it.
    pub scale: f64,
    /// Font family as the backend knows it.
    pub font: &'static str,
    /// Chart background.
    pub background: RGBColor,
    /// Axes, labels, text.
    pub foreground: RGBColor,
    /// Grid lines.
    pub grid: RGBColor,
}

impl Theme {
    /// Dark text on white.
    pub fn light(scale: f64) -> Self {
        Theme {
            scale: sane_scale(scale),
            font: "sans-serif",
            background: WHITE,
            foreground: RGBColor(0x1b, 0x1b, 0x1b),
            grid: RGBColor(0xdd, 0xdd, 0xdd),
        }
    }

    /// Light text on near-black (the page follows the OS setting).
    pub fn dark(scale: f64) -> Self {
        Theme {
            scale: sane_scale(scale),
            font: "sans-serif",
            background: RGBColor(0x16, 0x16, 0x16),
            foreground: RGBColor(0xe8, 0xe8, 0xe8),
            grid: RGBColor(0x3a, 0x3a, 0x3a),
        }
    }

    /// `v` CSS pixels in device pixels (at least 1).
    pub fn px(&self, v: f64) -> u32 {
        ((v * self.scale).round() as u32).max(1)
    }

    /// A text style of `size` CSS pixels in the foreground colour.
    pub fn text(&self, size: f64) -> TextStyle<'static> {
        (self.font, size * self.scale)
            .into_font()
            .color(&self.foreground)
    }

    /// As [`Theme::text`], centred on its anchor.
    pub fn text_centered(&self, size: f64) -> TextStyle<'static> {
        self.text(size).pos(Pos::new(HPos::Center, VPos::Center))
    }
}

fn sane_scale(s: f64) -> f64 {
    if s.is_finite() && s > 0.0 { s } else { 1.0 }
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mark {
    /// A solid line (a model, or the s analyzer in the paper's figures).
    Line,
    /// A dashed line (the p analyzer, as in the paper's figures).
    Dashed,
    /// Filled circles (measured points).
    Markers,
}

/// One labelled series of (x, y) points.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    pub color: RGBColor,
    pub mark: Mark,
    pub points: Vec<(f64, f64)>,
    /// Error bars: each point's half-width U in y units (drawn from y − U to y + U, clipped
    /// to the plot; NaN or ≤ 0: no bar), one per point, or empty for none. What U is (e.g.
    /// an expanded uncertainty k·u_c) is the caller's to say.
    pub errors: Vec<f64>,
}

impl Series {
    /// A series without error bars.
    pub fn new(
        label: impl Into<String>,
        color: RGBColor,
        mark: Mark,
        points: Vec<(f64, f64)>,
    ) -> Self {
        Series {
            label: label.into(),
            color,
            mark,
            points,
            errors: Vec::new(),
        }
    }
}

/// A point a pointer can hover: its backend pixel position and what to say about it.
#[derive(Clone, Debug, PartialEq)]
pub struct Hover {
    pub x: i32,
    pub y: i32,
    pub readout: Readout,
}

impl Hover {
    /// What the target reads, formatted now.
    pub fn text(&self) -> String {
        self.readout.text()
    }
}

/// A hover target's read-out: a template shared by every target of a series (or a map)
/// and this target's values, formatted only when read. A chart has a target per drawn
/// point — a model curve's 720, a map's thousands of cells — and formatting every one on
/// each redraw cost more than drawing them.
#[derive(Clone, Debug, PartialEq)]
pub struct Readout {
    template: std::sync::Arc<[Piece]>,
    values: [f64; 3],
}

/// A piece of a [`Readout`] template.
#[derive(Clone, Debug, PartialEq)]
pub enum Piece {
    Text(String),
    /// The target's value number `k` (0…2), as [`fmt_value`] writes it.
    Value(usize),
}

impl Readout {
    /// `template` filled with `values`.
    pub fn new(template: std::sync::Arc<[Piece]>, values: [f64; 3]) -> Readout {
        Readout { template, values }
    }

    /// A fixed text.
    pub fn fixed(text: impl Into<String>) -> Readout {
        Readout::new(std::sync::Arc::new([Piece::Text(text.into())]), [0.0; 3])
    }

    /// The read-out as text.
    pub fn text(&self) -> String {
        let mut s = String::new();
        for p in self.template.iter() {
            match p {
                Piece::Text(t) => s.push_str(t),
                Piece::Value(k) => s.push_str(&fmt_value(self.values[*k])),
            }
        }
        s
    }
}

/// The nearest hover target within `radius` backend pixels of (x, y).
pub fn nearest_hover(targets: &[Hover], x: f64, y: f64, radius: f64) -> Option<&Hover> {
    targets
        .iter()
        .map(|h| (h, (f64::from(h.x) - x).hypot(f64::from(h.y) - y)))
        .filter(|(_, d)| *d <= radius)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(h, _)| h)
}

/// One colour per sample: the colour-blind-safe palette of Okabe & Ito (2008), which reads
/// on light and dark backgrounds — the first eight of [`QUALITATIVE`].
pub const PALETTE: [RGBColor; 8] = {
    let mut p = [RGBColor(0, 0, 0); 8];
    let mut i = 0;
    while i < p.len() {
        p[i] = QUALITATIVE[i];
        i += 1;
    }
    p
};

/// 24 colours for unordered sets (samples, models): Okabe & Ito's eight, then sixteen
/// more, each chosen in turn (greedily, from the sRGB grid of step 15) as the farthest in
/// Oklab from those before it among the colours of lightness 0.45–0.75 and chroma ≥ 0.06
/// (they read on white and on near-black). Any two of the 24 are ≥ 0.11 apart in Oklab
/// (a just-noticeable difference is about 0.02).
pub const QUALITATIVE: [RGBColor; 24] = [
    RGBColor(0xd5, 0x5e, 0x00),
    RGBColor(0x00, 0x72, 0xb2),
    RGBColor(0x00, 0x9e, 0x73),
    RGBColor(0xcc, 0x79, 0xa7),
    RGBColor(0xe6, 0x9f, 0x00),
    RGBColor(0x56, 0xb4, 0xe9),
    RGBColor(0xf0, 0xe4, 0x42),
    RGBColor(0x99, 0x99, 0x99),
    RGBColor(0x96, 0x00, 0xff),
    RGBColor(0x96, 0x0f, 0x69),
    RGBColor(0x00, 0x00, 0xff),
    RGBColor(0xff, 0x0f, 0xff),
    RGBColor(0x5a, 0x5a, 0x00),
    RGBColor(0x0f, 0xd2, 0x00),
    RGBColor(0xff, 0x00, 0x69),
    RGBColor(0x78, 0x78, 0xff),
    RGBColor(0xc3, 0x2d, 0xb4),
    RGBColor(0x96, 0x2d, 0x00),
    RGBColor(0x5a, 0x3c, 0xb4),
    RGBColor(0x96, 0x87, 0x00),
    RGBColor(0x87, 0x5a, 0x78),
    RGBColor(0xd2, 0x78, 0xff),
    RGBColor(0x69, 0xc3, 0x87),
    RGBColor(0xff, 0x78, 0x69),
];

/// The `i`-th colour of an unordered set: [`QUALITATIVE`] (24 distinct colours, cycling
/// after that).
pub fn color(i: usize) -> RGBColor {
    QUALITATIVE[i % QUALITATIVE.len()]
}

/// The `i`-th of `n` colours of an ordered family (curves over θi, over λ): viridis from
/// 0.1 to 0.9, evenly spaced, so the order reads from dark blue to yellow-green and every
/// member differs (20 members are ≥ 0.029 apart in Oklab); the ends of viridis are left
/// out, too dark on a dark background and too light on white.
pub fn sequential(i: usize, n: usize) -> RGBColor {
    let t = if n > 1 {
        i.min(n - 1) as f64 / (n - 1) as f64
    } else {
        0.5
    };
    viridis(0.1 + 0.8 * t)
}

/// Viridis (van der Walt & Smith 2015), interpolated between five of its anchors; `t` in
/// [0, 1], clamped (non-finite → 0).
pub fn viridis(t: f64) -> RGBColor {
    const A: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (A[i], A[i + 1]);
    let mix = |u: f64, v: f64| (u + (v - u) * f).round().clamp(0.0, 255.0) as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Whole decades around the positive finite values (1e-3..1 when there are none).
pub fn log_range(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| *v > 0.0 && v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return (1e-3, 1.0);
    }
    let lo = 10f64.powf(lo.log10().floor());
    let hi = 10f64.powf(hi.log10().ceil());
    if hi > lo {
        (lo, hi)
    } else {
        (lo / 10.0, hi * 10.0)
    }
}

/// The least and greatest finite value, if any.
pub(crate) fn finite_bounds(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |b, v| {
            Some(b.map_or((v, v), |(lo, hi): (f64, f64)| (lo.min(v), hi.max(v))))
        })
}

/// The finite range of `values`, padded by 5 % (and widened when flat); (0, 1) when empty.
pub fn linear_range(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let Some((lo, hi)) = finite_bounds(values) else {
        return (0.0, 1.0);
    };
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.5 * lo.abs().max(1e-12)
    };
    (lo - pad, hi + pad)
}

/// A compact number for read-outs and tick labels: 4 significant digits.
pub fn fmt_value(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let decimals = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.3e}")
    }
}

/// A tick label: at most four decimals, trailing zeros dropped, "0" for values that are
/// zero to rounding (a tick at −2.2e-16 reads "0"); exponent form outside [1e-3, 1e5).
pub fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-3..1e5).contains(&a) && a > 1e-12 {
        return format!("{v:.1e}");
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// A chart-drawing error as text.
pub(crate) fn err<E: std::fmt::Display>(e: E) -> String {
    format!("drawing failed: {e}")
}

#[cfg(feature = "embedded-font")]
mod font {
    use plotters::style::FontStyle;
    use std::sync::Once;

    /// DejaVu Sans (Bitstream Vera license, `assets/`).
    const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
    static ONCE: Once = Once::new();

    /// Registers the embedded DejaVu Sans as `sans-serif` (normal and bold), once.
    pub fn register_embedded_font() {
        ONCE.call_once(|| {
            for style in [FontStyle::Normal, FontStyle::Bold] {
                // The bytes are a valid font compiled in; registering cannot fail for them.
                let _ = plotters::style::register_font("sans-serif", style, FONT);
            }
        });
    }
}

#[cfg(feature = "embedded-font")]
pub use font::register_embedded_font;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_range_spans_whole_decades() {
        assert_eq!(log_range([0.004, 23.0, -1.0, f64::NAN]), (1e-3, 100.0));
        assert_eq!(log_range([]), (1e-3, 1.0));
        assert_eq!(log_range([1.0]), (0.1, 10.0));
    }

    #[test]
    fn linear_range_pads_and_widens() {
        let (lo, hi) = linear_range([1.0, 3.0]);
        assert!((lo - 0.9).abs() < 1e-12 && (hi - 3.1).abs() < 1e-12);
        let (lo, hi) = linear_range([2.0]);
        assert!(lo < 2.0 && hi > 2.0);
    }

    #[test]
    fn viridis_ends_are_its_anchors() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(f64::NAN), RGBColor(68, 1, 84));
    }

    #[test]
    fn nearest_hover_picks_the_closest_within_the_radius() {
        let t = [
            Hover {
                x: 0,
                y: 0,
                readout: Readout::fixed("a"),
            },
            Hover {
                x: 10,
                y: 0,
                readout: Readout::fixed("b"),
            },
        ];
        assert_eq!(nearest_hover(&t, 7.0, 1.0, 5.0).unwrap().text(), "b");
        assert!(nearest_hover(&t, 50.0, 50.0, 5.0).is_none());
    }

    #[test]
    fn ticks_drop_trailing_zeros_and_rounding_noise() {
        assert_eq!(fmt_tick(10.0), "10");
        assert_eq!(fmt_tick(0.25), "0.25");
        assert_eq!(fmt_tick(-2.220446049250313e-16), "0");
        assert_eq!(fmt_tick(-0.4), "-0.4");
        assert_eq!(fmt_tick(2.5e5), "2.5e5");
    }

    #[test]
    fn values_read_with_four_significant_digits() {
        assert_eq!(fmt_value(1.23456), "1.235");
        assert_eq!(fmt_value(1234.56), "1235");
        assert_eq!(fmt_value(0.0123456), "0.01235");
        assert_eq!(fmt_value(1.5e-6), "1.500e-6");
    }
}
