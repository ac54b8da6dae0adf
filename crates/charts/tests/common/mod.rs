//! A drawing backend that records what a chart draws — text with its laid-out bounding
//! box (DejaVu Sans, as the CLI draws), rectangles, paths and circles — so tests can check
//! the geometry of a chart instead of its pixels.
#![allow(dead_code)]

use plotters::prelude::*;
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind, FontTransform,
    text_anchor::{HPos, VPos},
};
use std::sync::Once;

/// (x0, y0, x1, y1) in backend pixels.
pub type Rect = (i32, i32, i32, i32);

/// A circle's centre and colour.
pub type CircleEl = ((i32, i32), (u8, u8, u8));

#[derive(Debug, Clone)]
pub struct TextEl {
    pub text: String,
    pub bbox: Rect,
}

#[derive(Debug, Clone)]
pub struct RectEl {
    pub rect: Rect,
    pub color: (u8, u8, u8),
    pub filled: bool,
}

#[derive(Debug, Clone)]
pub struct PathEl {
    pub points: Vec<(i32, i32)>,
    pub color: (u8, u8, u8),
}

#[derive(Default, Debug)]
pub struct Recording {
    pub texts: Vec<TextEl>,
    pub rects: Vec<RectEl>,
    pub paths: Vec<PathEl>,
    pub circles: Vec<CircleEl>,
    /// Filled polygons (vertices and colour).
    pub polygons: Vec<PathEl>,
}

pub struct Recorder<'a> {
    pub size: (u32, u32),
    pub out: &'a mut Recording,
}

#[derive(Debug)]
pub struct NoError;
impl std::fmt::Display for NoError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("recorder")
    }
}
impl std::error::Error for NoError {}

fn rgb(c: BackendColor) -> (u8, u8, u8) {
    c.rgb
}

impl DrawingBackend for Recorder<'_> {
    type ErrorType = NoError;

    fn get_size(&self) -> (u32, u32) {
        self.size
    }
    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<NoError>> {
        Ok(())
    }
    fn present(&mut self) -> Result<(), DrawingErrorKind<NoError>> {
        Ok(())
    }
    fn draw_pixel(
        &mut self,
        _: BackendCoord,
        _: BackendColor,
    ) -> Result<(), DrawingErrorKind<NoError>> {
        Ok(())
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<NoError>> {
        self.out.paths.push(PathEl {
            points: vec![from, to],
            color: rgb(style.color()),
        });
        Ok(())
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        ul: BackendCoord,
        br: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<NoError>> {
        self.out.rects.push(RectEl {
            rect: (ul.0, ul.1, br.0, br.1),
            color: rgb(style.color()),
            filled: fill,
        });
        Ok(())
    }
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<NoError>> {
        self.out.paths.push(PathEl {
            points: path.into_iter().collect(),
            color: rgb(style.color()),
        });
        Ok(())
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<NoError>> {
        self.out.polygons.push(PathEl {
            points: vert.into_iter().collect(),
            color: rgb(style.color()),
        });
        Ok(())
    }
    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        _r: u32,
        style: &S,
        _fill: bool,
    ) -> Result<(), DrawingErrorKind<NoError>> {
        self.out.circles.push((center, rgb(style.color())));
        Ok(())
    }
    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<NoError>> {
        // The box the default rasterizer fills: the layout box, moved by the anchor and
        // turned by the transform about `pos` (plotters-backend's `draw_text`).
        let ((x0, y0), (x1, y1)) = style
            .layout_box(text)
            .map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
        let (w, h) = (x1 - x0, y1 - y0);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -w,
            HPos::Center => -w / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -h / 2,
            VPos::Bottom => -h,
        };
        let t = style.transform();
        let corners =
            [(dx, dy), (dx + w, dy), (dx, dy + h), (dx + w, dy + h)].map(|(x, y)| match t {
                FontTransform::None => (x, y),
                _ => t.transform(x, y),
            });
        let xs = corners.map(|c| c.0 + pos.0);
        let ys = corners.map(|c| c.1 + pos.1);
        self.out.texts.push(TextEl {
            text: text.to_string(),
            bbox: (
                *xs.iter().min().unwrap(),
                *ys.iter().min().unwrap(),
                *xs.iter().max().unwrap(),
                *ys.iter().max().unwrap(),
            ),
        });
        Ok(())
    }
}

/// Registers DejaVu Sans as sans-serif (what `embedded-font` does for the CLI).
pub fn font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let f: &'static [u8] = include_bytes!("../../assets/DejaVuSans.ttf");
        let _ = plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, f);
    });
}

/// Records what `draw` draws on a `w × h` area.
pub fn record<T>(
    w: u32,
    h: u32,
    draw: impl FnOnce(&DrawingArea<Recorder<'_>, plotters::coord::Shift>) -> T,
) -> (Recording, T) {
    font();
    let mut out = Recording::default();
    let t = {
        let root = Recorder {
            size: (w, h),
            out: &mut out,
        }
        .into_drawing_area();
        draw(&root)
    };
    (out, t)
}

pub fn overlap(a: Rect, b: Rect) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

pub fn inside(p: (i32, i32), r: Rect) -> bool {
    p.0 >= r.0 && p.0 <= r.2 && p.1 >= r.1 && p.1 <= r.3
}

/// Whether the segment a–b passes through r (sampled every pixel).
pub fn crosses(a: (i32, i32), b: (i32, i32), r: Rect) -> bool {
    let n = (a.0 - b.0).abs().max((a.1 - b.1).abs()).max(1);
    (0..=n).any(|k| {
        let t = f64::from(k) / f64::from(n);
        let p = (
            (f64::from(a.0) + t * f64::from(b.0 - a.0)).round() as i32,
            (f64::from(a.1) + t * f64::from(b.1 - a.1)).round() as i32,
        );
        inside(p, r)
    })
}

pub fn grow(r: Rect, d: i32) -> Rect {
    (r.0 - d, r.1 - d, r.2 + d, r.3 + d)
}

/// Tick-like labels: texts that read as a number.
pub fn numeric(texts: &[TextEl]) -> Vec<(f64, Rect)> {
    texts
        .iter()
        .filter_map(|t| {
            let v: f64 = t
                .text
                .replace('−', "-")
                .trim_end_matches('°')
                .parse()
                .ok()?;
            Some((v, t.bbox))
        })
        .collect()
}
