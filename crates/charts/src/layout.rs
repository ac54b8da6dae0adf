//! Where a legend goes: the legend box of a chart (its entries' samples drawn as the
//! series are), and an occupancy grid of what a chart has drawn, so that the legend is put
//! where it covers nothing — or beside the plot when no such place exists.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::{Mark, Series, Theme, err};

/// A rectangle in backend pixels: (x0, y0) top left, (x1, y1) bottom right, exclusive.
pub(crate) type PxRect = (i32, i32, i32, i32);

/// A legend: one row per entry, a sample of its mark and its label, in columns when it
/// must fit a height.
#[derive(Clone)]
pub(crate) struct Legend {
    entries: Vec<(String, RGBColor, Mark)>,
    row_h: i32,
    sample_w: i32,
    pad: i32,
    col_w: i32,
    rows: usize,
    cols: usize,
}

impl Legend {
    /// The legend of the labelled `series` and `extra` entries; `None` when there is none.
    pub(crate) fn new<DB: DrawingBackend>(
        area: &DrawingArea<DB, Shift>,
        theme: &Theme,
        series: &[Series],
        extra: Vec<(String, RGBColor, Mark)>,
    ) -> Option<Self> {
        let entries: Vec<(String, RGBColor, Mark)> = series
            .iter()
            .filter(|s| !s.label.is_empty())
            .map(|s| (s.label.clone(), s.color, s.mark))
            .chain(extra)
            .collect();
        if entries.is_empty() {
            return None;
        }
        let style = theme.text(12.0);
        let (mut tw, mut th) = (0, 0);
        for (label, _, _) in &entries {
            let (w, h) = text_size(area, label, &style);
            tw = tw.max(w);
            th = th.max(h);
        }
        let pad = theme.px(6.0) as i32;
        let sample_w = theme.px(24.0) as i32;
        Some(Legend {
            rows: entries.len(),
            cols: 1,
            entries,
            row_h: th.max(theme.px(12.0) as i32) + theme.px(5.0) as i32,
            sample_w,
            pad,
            col_w: sample_w + theme.px(6.0) as i32 + tw + pad,
        })
    }

    /// The same legend in as many columns as it needs to be at most `max_h` tall.
    pub(crate) fn fit_height(&self, max_h: i32) -> Self {
        let n = self.entries.len();
        let rows = (((max_h - 2 * self.pad) / self.row_h).max(1) as usize).min(n);
        let cols = n.div_ceil(rows);
        Legend {
            cols,
            rows: n.div_ceil(cols),
            ..self.clone()
        }
    }

    /// Width and height in pixels.
    pub(crate) fn size(&self) -> (i32, i32) {
        (
            self.cols as i32 * self.col_w + self.pad,
            self.rows as i32 * self.row_h + 2 * self.pad - self.row_h / 4,
        )
    }

    /// Draws the legend with its top left corner at backend pixel `at`.
    pub(crate) fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        theme: &Theme,
        at: (i32, i32),
    ) -> Result<(), String> {
        let base = area.get_base_pixel();
        let (x0, y0) = (at.0 - base.0, at.1 - base.1);
        let (w, h) = self.size();
        area.draw(&Rectangle::new(
            [(x0, y0), (x0 + w, y0 + h)],
            theme.background.mix(0.9).filled(),
        ))
        .map_err(err)?;
        area.draw(&Rectangle::new(
            [(x0, y0), (x0 + w, y0 + h)],
            theme.foreground.stroke_width(theme.px(1.0)),
        ))
        .map_err(err)?;
        let text = theme.text(12.0).pos(Pos::new(HPos::Left, VPos::Center));
        for (k, (label, color, mark)) in self.entries.iter().enumerate() {
            let (col, row) = (k / self.rows, k % self.rows);
            let x = x0 + self.pad + col as i32 * self.col_w;
            let y = y0 + self.pad + row as i32 * self.row_h + self.row_h * 3 / 8;
            self.draw_sample(area, theme, *mark, *color, x, y)?;
            area.draw(&Text::new(
                label.clone(),
                (x + self.sample_w + theme.px(6.0) as i32, y),
                text.clone(),
            ))
            .map_err(err)?;
        }
        Ok(())
    }

    /// The sample of a mark as the series draws it: a line, the same dashes, a dot.
    fn draw_sample<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        theme: &Theme,
        mark: Mark,
        color: RGBColor,
        x: i32,
        y: i32,
    ) -> Result<(), String> {
        let stroke = color.stroke_width(theme.px(2.0));
        let w = self.sample_w;
        match mark {
            Mark::Line => area
                .draw(&PathElement::new(vec![(x, y), (x + w, y)], stroke))
                .map_err(err),
            Mark::Dashed => {
                for (a, b) in dashes(theme, x, x + w) {
                    area.draw(&PathElement::new(vec![(a, y), (b, y)], stroke))
                        .map_err(err)?;
                }
                Ok(())
            }
            Mark::Markers => area
                .draw(&Circle::new((x + w / 2, y), theme.px(3.0), color.filled()))
                .map_err(err),
        }
    }
}

/// The dash and gap lengths (pixels) of a dashed series and of its legend sample.
pub(crate) fn dash_pattern(theme: &Theme) -> (u32, u32) {
    (theme.px(6.0), theme.px(4.0))
}

/// The dashes from pixel `from` to `to` along one direction, as (start, end) pairs.
pub(crate) fn dashes(theme: &Theme, from: i32, to: i32) -> Vec<(i32, i32)> {
    let (dash, gap) = dash_pattern(theme);
    let mut out = Vec::new();
    let mut a = from;
    while a < to {
        let b = (a + dash as i32).min(to);
        out.push((a, b));
        a = b + gap as i32;
    }
    out
}

/// The area a chart is built on: `area` less its margins (`reserve` more on the right,
/// for a legend beside the plot), below the title when there is one.
pub(crate) fn frame<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    title: Option<&str>,
    top: u32,
    reserve: i32,
) -> Result<DrawingArea<DB, Shift>, String> {
    let m = theme.px(12.0);
    let inner = area.margin(top, 0, m, m + reserve.max(0) as u32);
    match title {
        Some(t) => inner.titled(t, theme.text(16.0)).map_err(err),
        None => Ok(inner),
    }
}

/// The pixel size of `text` in `style` (estimated from its length when the backend cannot
/// measure).
pub(crate) fn text_size<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    style: &TextStyle<'_>,
) -> (i32, i32) {
    area.estimate_text_size(text, style).map_or_else(
        |_| {
            let s = style.font.get_size();
            ((0.6 * s * text.chars().count() as f64) as i32, s as i32)
        },
        |(w, h)| (w as i32, h as i32),
    )
}

/// What a chart has drawn inside a rectangle, on a grid of square cells: a cell counts
/// once anything drawn passes through it.
pub(crate) struct Occupancy {
    rect: PxRect,
    cell: i32,
    nx: usize,
    ny: usize,
    /// Drawn cells, then (after [`Occupancy::finish`]) their summed-area table, one row
    /// and column larger.
    grid: Vec<u32>,
    summed: Vec<u32>,
}

impl Occupancy {
    pub(crate) fn new(rect: PxRect, cell: i32) -> Self {
        let cell = cell.max(1);
        let nx = ((rect.2 - rect.0).max(0) / cell + 1) as usize;
        let ny = ((rect.3 - rect.1).max(0) / cell + 1) as usize;
        Occupancy {
            rect,
            cell,
            nx,
            ny,
            grid: vec![0; nx * ny],
            summed: Vec::new(),
        }
    }

    /// Marks the cell of pixel (x, y) (nothing outside the rectangle).
    pub(crate) fn point(&mut self, x: i32, y: i32) {
        if x < self.rect.0 || y < self.rect.1 || x >= self.rect.2 || y >= self.rect.3 {
            return;
        }
        let i = ((x - self.rect.0) / self.cell) as usize;
        let j = ((y - self.rect.1) / self.cell) as usize;
        self.grid[j * self.nx + i] = 1;
    }

    /// Marks every cell a straight segment passes through.
    pub(crate) fn segment(&mut self, a: (i32, i32), b: (i32, i32)) {
        let (dx, dy) = (f64::from(b.0 - a.0), f64::from(b.1 - a.1));
        let len = dx.hypot(dy);
        if !len.is_finite() || len > 1e6 {
            return;
        }
        let steps = (2.0 * len / f64::from(self.cell)).ceil().max(1.0) as i32;
        for k in 0..=steps {
            let t = f64::from(k) / f64::from(steps);
            self.point(
                (f64::from(a.0) + t * dx).round() as i32,
                (f64::from(a.1) + t * dy).round() as i32,
            );
        }
    }

    /// Marks a polyline.
    pub(crate) fn polyline(&mut self, pts: &[(i32, i32)]) {
        if let [p] = pts {
            self.point(p.0, p.1);
        }
        for w in pts.windows(2) {
            self.segment(w[0], w[1]);
        }
    }

    /// Marks every cell of a rectangle.
    pub(crate) fn rect(&mut self, r: PxRect) {
        let mut y = r.1;
        while y < r.3 + self.cell {
            let mut x = r.0;
            while x < r.2 + self.cell {
                self.point(x.min(r.2), y.min(r.3));
                x += self.cell;
            }
            y += self.cell;
        }
    }

    /// Marks what series drawn at these backend pixels cover: lines between consecutive
    /// points, markers at each point.
    pub(crate) fn series(&mut self, mark: Mark, pts: &[(i32, i32)]) {
        match mark {
            Mark::Markers => pts.iter().for_each(|p| self.point(p.0, p.1)),
            Mark::Line | Mark::Dashed => self.polyline(pts),
        }
    }

    fn finish(&mut self) {
        let (nx, ny) = (self.nx, self.ny);
        let mut s = vec![0u32; (nx + 1) * (ny + 1)];
        for j in 0..ny {
            for i in 0..nx {
                s[(j + 1) * (nx + 1) + i + 1] =
                    self.grid[j * nx + i] + s[j * (nx + 1) + i + 1] + s[(j + 1) * (nx + 1) + i]
                        - s[j * (nx + 1) + i];
            }
        }
        self.summed = s;
    }

    /// Drawn cells touching the pixels x0..x1 × y0..y1.
    fn count(&self, x0: i32, y0: i32, x1: i32, y1: i32) -> u32 {
        let ci = |x: i32| (((x - self.rect.0) / self.cell).clamp(0, self.nx as i32)) as usize;
        let cj = |y: i32| (((y - self.rect.1) / self.cell).clamp(0, self.ny as i32)) as usize;
        let (i0, i1) = (ci(x0), (ci(x1 - 1) + 1).min(self.nx));
        let (j0, j1) = (cj(y0), (cj(y1 - 1) + 1).min(self.ny));
        if i1 <= i0 || j1 <= j0 {
            return 0;
        }
        let w = self.nx + 1;
        let s = &self.summed;
        s[j1 * w + i1] + s[j0 * w + i0] - s[j0 * w + i1] - s[j1 * w + i0]
    }

    /// The top left corner of a `size` box inside the rectangle (`inset` pixels from its
    /// edges) that covers nothing drawn within `gap` pixels, nearest a corner (upper
    /// right first, then upper left, lower right, lower left); `None` when there is none.
    pub(crate) fn place(&mut self, size: (i32, i32), gap: i32, inset: i32) -> Option<(i32, i32)> {
        self.finish();
        let (w, h) = size;
        let (rx0, ry0, rx1, ry1) = (
            self.rect.0 + inset,
            self.rect.1 + inset,
            self.rect.2 - inset,
            self.rect.3 - inset,
        );
        if rx1 - rx0 < w || ry1 - ry0 < h {
            return None;
        }
        let mut best: Option<(i32, (i32, i32))> = None;
        let step = self.cell;
        let xs = candidates(rx0, rx1 - w, step);
        let ys = candidates(ry0, ry1 - h, step);
        for &y in &ys {
            for &x in &xs {
                if self.count(x - gap, y - gap, x + w + gap, y + h + gap) > 0 {
                    continue;
                }
                let (left, right) = (x - rx0, rx1 - (x + w));
                let (top, bottom) = (y - ry0, ry1 - (y + h));
                let cost = [
                    right + top,
                    left + top + 1,
                    right + bottom + 2,
                    left + bottom + 3,
                ]
                .into_iter()
                .min()
                .unwrap_or(0);
                if best.is_none_or(|(c, _)| cost < c) {
                    best = Some((cost, (x, y)));
                }
            }
        }
        best.map(|b| b.1)
    }
}

/// `lo`, `lo + step`, …, and `hi` itself.
fn candidates(lo: i32, hi: i32, step: i32) -> Vec<i32> {
    let mut v: Vec<i32> = (0..)
        .map(|k| lo + k * step)
        .take_while(|x| *x < hi)
        .collect();
    v.push(hi);
    v
}

/// The drawn pixel rectangle of a chart's plotting area.
pub(crate) fn plot_rect<DB: DrawingBackend, CT: CoordTranslate>(
    area: &DrawingArea<DB, CT>,
) -> PxRect {
    let (xr, yr) = area.get_pixel_range();
    (xr.start, yr.start, xr.end, yr.end)
}
