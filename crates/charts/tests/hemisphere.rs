//! The hemisphere disc and the 3-D lobe on the recording backend: cells land at the pixels
//! computed by hand from the documented layout, the colour bar spans the decades of the
//! data, cells without a value are grey, and yaw turns the lobe.

mod common;

use common::{PathEl, record};
use plotters::prelude::*;
use specula_charts::hemisphere::{NO_DATA, colour_range, diverging};
use specula_charts::{
    DiscLayout, HemiMark, HemiScale, HemisphereChart, LobeChart, Theme, draw_hemisphere, draw_lobe,
    viridis,
};

/// θr centres 15, 45, 75 (edges 0, 30, 60, 90), φr centres 0, 90, 180, 270; every cell
/// missing but (45°, 90°) = 0.5 and (15°, 180°) = 0.005 sr⁻¹.
fn chart() -> HemisphereChart {
    let mut values = vec![f64::NAN; 12];
    values[4 + 1] = 0.5;
    values[2] = 0.005;
    HemisphereChart {
        title: "test".into(),
        theta_i_deg: 30.0,
        theta_r_deg: vec![15.0, 45.0, 75.0],
        phi_r_deg: vec![0.0, 90.0, 180.0, 270.0],
        values,
        scale: HemiScale::LogBrdf,
        marks: Vec::new(),
    }
}

/// Whether `p` is inside the polygon (even-odd rule).
fn contains(poly: &[(i32, i32)], p: (f64, f64)) -> bool {
    let mut inside = false;
    let n = poly.len();
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + n - 1) % n]);
        let (ax, ay, bx, by) = (
            f64::from(a.0),
            f64::from(a.1),
            f64::from(b.0),
            f64::from(b.1),
        );
        if (ay > p.1) != (by > p.1) && p.0 < (bx - ax) * (p.1 - ay) / (by - ay) + ax {
            inside = !inside;
        }
    }
    inside
}

fn rgb(c: RGBColor) -> (u8, u8, u8) {
    (c.0, c.1, c.2)
}

#[test]
fn the_layout_is_the_documented_arithmetic() {
    // 600 × 400 at scale 1: x 10 … 490, y 40 … 366 → a square of 326, radius 163 − 24.
    let d = DiscLayout::of((600, 400), (0, 0), &Theme::light(1.0));
    assert_eq!((d.cx, d.cy, d.radius_px), (250.0, 203.0, 139.0));
    // Scale 2 doubles every size: x 20 … 980, y 80 … 732 → radius 326 − 48.
    let d2 = DiscLayout::of((1200, 800), (0, 0), &Theme::light(2.0));
    assert_eq!((d2.cx, d2.cy, d2.radius_px), (500.0, 406.0, 278.0));
    // φr = 0° left, 90° up, 180° right; the rim is θr = 90°.
    assert_eq!(d.pixel(90.0, 0.0), (111.0, 203.0));
    let (x, y) = d.pixel(45.0, 90.0);
    assert!((x - 250.0).abs() < 1e-9 && (y - 133.5).abs() < 1e-9);
    assert_eq!(d.pixel(30.0, 180.0).0, 250.0 + 139.0 / 3.0);
    let (t, p) = d.direction(250.0, 203.0 + 69.5).unwrap();
    assert!((t - 45.0).abs() < 1e-9 && (p - 270.0).abs() < 1e-9);
    assert!(d.direction(250.0, 203.0 - 140.0).is_none());
}

#[test]
fn a_cell_lands_where_computed_by_hand_in_its_colour() {
    let (rec, hovers) = record(600, 400, |root| {
        draw_hemisphere(root, &Theme::light(1.0), &chart()).unwrap()
    });
    // One target per cell; the cell (45°, 90°) at (250, 133.5) rounded.
    assert_eq!(hovers.len(), 12);
    let h = hovers
        .iter()
        .find(|h| h.text().starts_with("θr = 45.00°, φr = 90.00°"))
        .unwrap();
    assert_eq!((h.x, h.y), (250, 134));
    assert!(h.text().ends_with("BRDF = 0.5000 sr⁻¹"), "{}", h.text());
    // Decades 1e-3 … 1 around 0.005 and 0.5: t = (log₁₀ 0.5 + 3) / 3, filled at its level
    // of 256.
    let level = |t: f64| (t * 255.0f64).round() / 255.0;
    let t = (0.5f64.log10() + 3.0) / 3.0;
    let want = rgb(viridis(level(t)));
    // Per ring, runs of one level: (15°) grey ×2, 0.005, grey; (45°) grey, 0.5, grey ×2;
    // (75°) grey ×4 — seven sectors.
    let cells: Vec<&PathEl> = rec.polygons.iter().collect();
    assert_eq!(cells.len(), 7);
    let hit: Vec<&&PathEl> = cells
        .iter()
        .filter(|p| contains(&p.points, (250.0, 133.5)))
        .collect();
    assert_eq!(hit.len(), 1, "one cell under (250, 133.5)");
    assert_eq!(hit[0].color, want);
    // (15°, 180°) at x = 250 + 139/6, coloured t = 1/3 (log₁₀ 0.005 = −2.30: t = 0.233).
    let t2 = (0.005f64.log10() + 3.0) / 3.0;
    let p2 = (250.0 + 139.0 / 6.0, 203.0);
    let hit2: Vec<_> = cells.iter().filter(|p| contains(&p.points, p2)).collect();
    assert_eq!(hit2.len(), 1);
    assert_eq!(hit2[0].color, rgb(viridis(level(t2))));
    // The other sectors are grey, and every other cell says so.
    assert_eq!(cells.iter().filter(|p| p.color == rgb(NO_DATA)).count(), 5);
    // The outer ring is one grey sector all round: it holds the rim's left and right.
    for p in [(250.0 - 130.0, 203.0), (250.0 + 130.0, 203.0)] {
        let hit: Vec<_> = cells.iter().filter(|c| contains(&c.points, p)).collect();
        assert_eq!(hit.len(), 1);
        assert_eq!(hit[0].color, rgb(NO_DATA));
    }
    assert_eq!(
        hovers
            .iter()
            .filter(|h| h.text().ends_with("no data"))
            .count(),
        10
    );
    // The specular direction (θi = 30°, φr = 180°) ringed at (296, 203).
    assert!(
        rec.circles.iter().any(|c| c.0 == (296, 203)),
        "{:?}",
        rec.circles
    );
}

#[test]
fn a_measured_direction_is_a_dot_in_its_colour_where_computed_by_hand() {
    // Two marks over the chart's grey: (60°, 135°) = 0.05 sr⁻¹ and (20°, 0°) = 0 (no
    // value on a log scale).
    let mut c = chart();
    c.marks = vec![
        HemiMark {
            theta_r_deg: 60.0,
            phi_r_deg: 135.0,
            value: 0.05,
        },
        HemiMark {
            theta_r_deg: 20.0,
            phi_r_deg: 0.0,
            value: 0.0,
        },
    ];
    let theme = Theme::light(1.0);
    let (rec, hovers) = record(600, 400, |root| draw_hemisphere(root, &theme, &c).unwrap());
    // The disc of 600 × 400: centre (250, 203), radius 139. (60°, 135°): r = 139 · 60/90 =
    // 92.667 px at 135° (left of up is φr 90° → 180°: x = 250 − r cos 135° = 315.53,
    // y = 203 − r sin 135° = 137.47) → (316, 137). (20°, 0°): r = 30.889 to the left →
    // (219, 203).
    let at = |p: (i32, i32)| -> Vec<(u8, u8, u8)> {
        rec.circles
            .iter()
            .filter(|c| c.0 == p)
            .map(|c| c.1)
            .collect()
    };
    // Decades 1e-3 … 1 (the cells' 0.005 and 0.5; 0.05 is inside): t = (log₁₀ 0.05 + 3) / 3
    // = 0.56633, level round(0.56633 · 255) = 144 of 255. Filled, then outlined.
    let fg = rgb(theme.foreground);
    assert_eq!(at((316, 137)), vec![rgb(viridis(144.0 / 255.0)), fg]);
    assert_eq!(at((219, 203)), vec![rgb(NO_DATA), fg]);
    // Each mark is a hover target there too, after the 12 cells'.
    assert_eq!(hovers.len(), 14);
    let h = hovers
        .iter()
        .find(|h| h.text() == "measured θr = 60.00°, φr = 135.0°, BRDF = 0.05000 sr⁻¹")
        .unwrap();
    assert_eq!((h.x, h.y), (316, 137));
    // A mark's value widens the colour scale as a cell's would: 50 sr⁻¹ tops it at 10².
    c.marks[1].value = 50.0;
    assert_eq!(colour_range(&c).1, 2.0);
}

#[test]
fn the_legend_spans_whole_decades_of_the_data() {
    let c = chart();
    assert_eq!(colour_range(&c), (-3.0, 0.0));
    let (rec, _) = record(600, 400, |root| {
        draw_hemisphere(root, &Theme::light(1.0), &c).unwrap()
    });
    let ticks: Vec<f64> = common::numeric(&rec.texts).iter().map(|t| t.0).collect();
    assert!(ticks.contains(&-3.0) && ticks.contains(&0.0), "{ticks:?}");
    assert!(rec.texts.iter().any(|t| t.text == "log₁₀ BRDF (sr⁻¹)"));
    assert!(rec.texts.iter().any(|t| t.text == "no data"));
    // The bar's strip: viridis from bottom (t ≈ 0) to top (t ≈ 1), beside the disc
    // (x from 250 + 139 + 40).
    let strip: Vec<_> = rec
        .rects
        .iter()
        .filter(|r| r.filled && r.rect.0 == 429)
        .collect();
    assert_eq!(strip.len(), 128);
    assert_eq!(strip[0].color, rgb(viridis(0.5 / 128.0)));
    // Six decades at most: 1e-9 … 1 is shown from 1e-6.
    let mut wide = chart();
    wide.values[2] = 1e-9;
    assert_eq!(colour_range(&wide), (-6.0, 0.0));
}

#[test]
fn residuals_are_symmetric_about_zero() {
    let mut c = chart();
    c.scale = HemiScale::Residual;
    c.values = vec![f64::NAN; 12];
    c.values[5] = 0.13;
    c.values[2] = 0.0;
    c.values[0] = -0.05;
    assert_eq!(colour_range(&c), (-0.2, 0.2));
    let (rec, _) = record(600, 400, |root| {
        draw_hemisphere(root, &Theme::light(1.0), &c).unwrap()
    });
    let zero = rec
        .polygons
        .iter()
        .find(|p| contains(&p.points, (250.0 + 139.0 / 6.0, 203.0)))
        .unwrap();
    // 0 is the scale's middle, level 128 of 255.
    assert_eq!(zero.color, rgb(diverging(128.0 / 255.0)));
    assert!(rec.texts.iter().any(|t| t.text == "log₁₀(model / data)"));
}

#[test]
fn yaw_turns_the_lobe_about_the_normal() {
    // A constant BRDF: every node on the unit hemisphere.
    let image = HemisphereChart {
        values: vec![0.2; 12],
        ..chart()
    };
    let pixel_of = |yaw: f64, phi: &str| {
        let lobe = LobeChart {
            image: image.clone(),
            yaw_deg: yaw,
            pitch_deg: 0.0,
        };
        let (rec, hovers) = record(600, 600, |root| {
            draw_lobe(root, &Theme::light(1.0), &lobe).unwrap()
        });
        assert!(rec.polygons.len() >= 8, "{} quads", rec.polygons.len());
        let h = hovers
            .iter()
            .find(|h| h.text().starts_with(&format!("θr = 75.00°, φr = {phi}°")))
            .unwrap();
        (h.x, h.y)
    };
    // Turned by 180°, the source side's node is where the specular side's was.
    let a = pixel_of(0.0, "0");
    let b = pixel_of(180.0, "180.0");
    assert!(
        (a.0 - b.0).abs() <= 1 && (a.1 - b.1).abs() <= 1,
        "{a:?} vs {b:?}"
    );
    // …and not where it was unturned.
    let c = pixel_of(0.0, "180.0");
    assert!((a.0 - c.0).abs() > 50, "{a:?} vs {c:?}");
}
