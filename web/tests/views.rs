//! The explorer's views natively (plotters' SVG backend): what each view draws from a
//! scientist's own data — both sides of the normal, a compared dataset with other sample
//! ids, the sliders' model on its own curve only, an empty view that says why.
#![cfg(not(target_arch = "wasm32"))]

use plotters::prelude::*;
use specula_data::{Dataset, DatasetBuilder, Point, Polarization, Sample};
use specula_web::explorer::{Drawn, Explorer, PageView};

mod common;

/// A scan of `ids` from θr = −60° to 60° in 5° steps (a specular lobe at +30°).
fn scan(ids: &[&str]) -> Dataset {
    common::lobe_scan(ids, None, -60, 60, 5)
}

fn view(kind: &str, dataset: u32) -> PageView {
    PageView::of_kind(kind, dataset).unwrap()
}

/// Draws `v`, and the θr of every hover target (the read-out's "θr = …°").
fn draw(ex: &Explorer, v: &PageView) -> (Drawn, Vec<f64>) {
    specula_charts::register_embedded_font();
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (900, 560)).into_drawing_area();
    let (hovers, drawn) = ex.draw_on(&root, v, 1.0).unwrap();
    let theta_r = hovers
        .iter()
        .filter_map(|h| {
            let text = h.text();
            let t = text.split("θr = ").nth(1)?;
            t.split('°').next()?.parse().ok()
        })
        .collect();
    (drawn, theta_r)
}

fn span(v: &[f64]) -> (f64, f64) {
    v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &x| {
        (a.0.min(x), a.1.max(x))
    })
}

#[test]
fn every_theta_r_view_draws_both_sides_of_the_normal() {
    let mut ex = Explorer::new();
    let h = ex.add("scan.csv", scan(&["A", "B"]), String::new());
    for kind in ["curves", "family", "fit", "map", "polar"] {
        let (drawn, theta_r) = draw(&ex, &view(kind, h));
        let axis = drawn.theta_r_range_deg;
        if kind != "polar" {
            let (lo, hi) = axis.unwrap_or_else(|| panic!("{kind}: no θr axis"));
            assert!(lo <= -60.0 && hi >= 60.0, "{kind}: θr axis {lo}..{hi}");
            assert!(lo >= -90.0 && hi <= 90.0, "{kind}: θr axis {lo}..{hi}");
        }
        if kind != "map" {
            // Read from what the pointer can reach: every measured θr, −60 through 60.
            assert_eq!(span(&theta_r), (-60.0, 60.0), "{kind}: hover targets");
        }
    }
    // Data on one side only keep the paper's 0..90°.
    let mut one = DatasetBuilder::new();
    let a = one.add_sample(Sample::new("C")).unwrap();
    for tr in (0..=88).step_by(2) {
        one.push(Point {
            sample: a,
            theta_i_deg: 30.0,
            phi_i_deg: 0.0,
            theta_r_deg: f64::from(tr),
            phi_r_deg: 180.0,
            lambda_nm: 1550.0,
            polarization: Polarization::S,
            brdf: 1.0,
            sigma: None,
            sigma_run: None,
        })
        .unwrap();
    }
    let h1 = ex.add("one-side", one.finish(), String::new());
    assert_eq!(
        draw(&ex, &view("curves", h1)).0.theta_r_range_deg,
        Some((0.0, 90.0))
    );
    // A figure that asks for its own range gets it.
    let mut paper = view("curves", h);
    paper.view.at_mut().unwrap().theta_r_range_deg = Some((0.0, 90.0));
    assert_eq!(draw(&ex, &paper).0.theta_r_range_deg, Some((0.0, 90.0)));
}

#[test]
fn a_compared_dataset_without_these_samples_is_drawn_and_said_so() {
    let mut ex = Explorer::new();
    let h = ex.add("ours", scan(&["A"]), String::new());
    let other = ex.add("theirs", scan(&["Z1", "Z2"]), String::new());
    let mut v = view("curves", h);
    v.view.at_mut().unwrap().samples = vec!["A".into()];
    v.view.at_mut().unwrap().pols = vec!["s".into()];
    let alone = draw(&ex, &v).0;
    v.overlay = Some(other);
    let (drawn, _) = draw(&ex, &v);
    // A's s curve and theirs: Z1 s and Z2 s.
    assert_eq!((alone.series, drawn.series), (1, 3));
    assert_eq!(drawn.notes.len(), 1, "{:?}", drawn.notes);
    assert!(
        drawn.notes[0].contains("theirs has no sample A") && drawn.notes[0].contains("Z1, Z2"),
        "{:?}",
        drawn.notes
    );
}

#[test]
fn the_sliders_model_is_drawn_over_its_own_curve_only() {
    let mut ex = Explorer::new();
    let h = ex.add("ours", scan(&["A", "B"]), String::new());
    let other = ex.add("other", scan(&["A"]), String::new());
    let curves: serde_json::Value = serde_json::from_str(
        &ex.curves_json(h, r#"{"samples":["A"],"pols":["s"]}"#)
            .unwrap(),
    )
    .unwrap();
    let params =
        specula_web::work::start_params(&curves[0].to_string(), r#"{"models":["beckmann"]}"#)
            .unwrap();
    let before: Vec<usize> = ["curves", "fit"]
        .iter()
        .map(|k| draw(&ex, &view(k, h)).0.series)
        .collect();
    ex.set_slider_model(h, "A", "s", 1550.0, 30.0, &params, "the beckmann start")
        .unwrap();
    for (k, n) in ["curves", "fit"].iter().zip(&before) {
        assert_eq!(draw(&ex, &view(k, h)).0.series, n + 1, "{k}: its own curve");
    }
    // Not over another sample, analyzer or dataset.
    let mut b = view("fit", h);
    b.view.at_mut().unwrap().samples = vec!["B".into()];
    assert_eq!(draw(&ex, &b).0.series, 1, "sample B: measured only");
    let mut p = view("fit", h);
    p.view.at_mut().unwrap().pols = vec!["p".into()];
    assert_eq!(draw(&ex, &p).0.series, 1, "analyzer p: measured only");
    assert_eq!(
        draw(&ex, &view("fit", other)).0.series,
        1,
        "another dataset"
    );
    // Cleared (its fits were replaced), it is drawn nowhere.
    ex.clear_slider_model();
    assert_eq!(draw(&ex, &view("curves", h)).0.series, before[0]);
}

#[test]
fn the_spectra_view_before_any_fit_says_what_to_run() {
    let mut ex = Explorer::new();
    let h = ex.add("ours", scan(&["A"]), String::new());
    let (drawn, _) = draw(&ex, &view("spectra", h));
    assert_eq!(drawn.series, 0);
    assert!(
        drawn.notes.iter().any(|n| n.contains("run Fit all λ")),
        "{:?}",
        drawn.notes
    );
}

#[test]
fn theta_r_views_draw_the_plane_of_incidence_and_say_what_is_left_out() {
    // At θi = 30°: θr = 20° at φr = 180° (specular side), θr = 40° stored at φr = 0° (the
    // source's side: θr = −40°), and two points out of the plane (φr = 90°, 270°).
    let mut b = DatasetBuilder::new();
    let a = b.add_sample(Sample::new("H")).unwrap();
    for (tr, pr, f) in [
        (20.0, 180.0, 1.0),
        (40.0, 0.0, 0.5),
        (30.0, 90.0, 7.0),
        (50.0, 270.0, 9.0),
    ] {
        b.push(Point {
            sample: a,
            theta_i_deg: 30.0,
            phi_i_deg: 0.0,
            theta_r_deg: tr,
            phi_r_deg: pr,
            lambda_nm: 1550.0,
            polarization: Polarization::S,
            brdf: f,
            sigma: None,
            sigma_run: None,
        })
        .unwrap();
    }
    let mut ex = Explorer::new();
    let h = ex.add("hemisphere", b.finish(), String::new());
    let (drawn, theta_r) = draw(&ex, &view("curves", h));
    let mut theta_r = theta_r;
    theta_r.sort_by(f64::total_cmp);
    assert_eq!(theta_r, [-40.0, 20.0]);
    assert_eq!(drawn.points, 2);
    assert!(
        drawn
            .notes
            .iter()
            .any(|n| n.starts_with("2 points of these curves lie out of the plane")),
        "{:?}",
        drawn.notes
    );
}

#[test]
fn the_pages_view_json_reads_with_its_dataset_theme_and_comparison() {
    let page = r#"{"kind":"fit","dataset":3,"samples":["A"],"pols":["s"],"lambda_nm":1550,
        "theta_i_deg":30,"dark":true,"param":"m","overlay":1}"#;
    let v: PageView = serde_json::from_str(page).unwrap();
    assert_eq!((v.dataset, v.dark, v.overlay), (3, true, Some(1)));
    let at = v.view.at().unwrap();
    assert!(matches!(v.view, specula_web::View::Fit(_)));
    assert_eq!(
        (at.samples.as_slice(), at.lambda_nm),
        (&["A".to_string()][..], 1550.0)
    );
    // An unknown kind is an error that names it and the valid ones.
    let e = serde_json::from_str::<PageView>(r#"{"kind":"histogram","dataset":0}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("histogram") && e.contains("curves"), "{e}");
    // The page starts from the figure layer's defaults: Fig. 1's 1550 nm and 30°.
    let start: serde_json::Value = serde_json::from_str(&Explorer::default_view()).unwrap();
    assert_eq!(start["kind"], "curves");
    assert_eq!(
        (start["lambda_nm"].as_f64(), start["theta_i_deg"].as_f64()),
        (Some(1550.0), Some(30.0))
    );
}

// ---- the hemisphere view and the material fit ---------------------------------------------

use specula_brdf::{Distribution, Geometry, Model, ModelParams};
use specula_web::explorer::{HemisphereView, MaterialKept};

/// The truth of the synthetic MERL file: the paper's Beckmann model, ρd 0.2, ρs 1,
/// m 0.3, n 1.5 (its Eq. (2), V-cavity), unpolarized.
fn truth() -> Model {
    Model::new(ModelParams::paper(
        Distribution::Beckmann,
        0.2,
        1.0,
        0.3,
        1.5,
    ))
    .unwrap()
}

/// A MERL grid of every channel the truth at each cell's node directions, opened as the
/// page opens a MERL file (its in-plane curves, the grid kept beside them).
fn merl_explorer() -> (Explorer, u32) {
    let model = truth();
    let grid = specula_data::merl::MerlGrid::from_fn(|ch, [ti, pi, tr, pr]| {
        let g = Geometry::new(ti, pi, tr, pr).ok()?;
        let l = specula_data::merl::CHANNEL_LABEL_NM[ch];
        model.eval(&g, l, Polarization::Unpolarized).ok()
    });
    let trs: Vec<f64> = (-89..=89).map(f64::from).collect();
    let (ds, _) = specula_data::resample::merl_in_plane_dataset(
        &grid,
        specula_data::merl::MerlInterp::Linear,
        Sample::new("synthetic"),
        &[15.0, 30.0, 45.0],
        &trs,
    )
    .unwrap();
    let mut ex = Explorer::new();
    let h = ex.add("synthetic.binary", ds, String::new());
    ex.attach_grid(h, grid).unwrap();
    (ex, h)
}

fn hemi(h: u32, theta_i_deg: f64, show: &str, kind: &str) -> HemisphereView {
    HemisphereView::build(
        h,
        "synthetic",
        "unpolarized",
        (546.1, theta_i_deg),
        show,
        kind,
        (30.0, 20.0),
        false,
    )
    .unwrap()
}

/// The hover target whose read-out starts with `prefix`, and its value after "= ".
fn hover_value(hovers: &[specula_charts::Hover], prefix: &str) -> f64 {
    let h = hovers
        .iter()
        .find(|h| h.text().starts_with(prefix))
        .unwrap_or_else(|| panic!("no target {prefix}"));
    let t = h.text();
    let v = t.rsplit("= ").next().unwrap();
    v.trim_end_matches(" sr⁻¹").parse().unwrap()
}

#[test]
fn a_merl_files_hemisphere_is_its_grid_at_the_chosen_incidence() {
    specula_charts::register_embedded_font();
    let (mut ex, h) = merl_explorer();
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (900, 600)).into_drawing_area();
    let v = hemi(h, 30.0, "data", "disc");
    let drawn = ex.draw_hemisphere_kept(&root, &v, 1.0).unwrap();
    assert_eq!(drawn.cells, 45 * 90);
    assert!(
        drawn.source().contains("MERL channel green"),
        "{}",
        drawn.source()
    );
    // The grid is the model at its nodes: between them, trilinear, close to the model.
    let (hovers, _, disc) = ex.draw_hemisphere_on(&root, &v, 1.0).unwrap();
    for (tr, pr, label) in [
        (31.0, 180.0, "180.0"),
        (51.0, 92.0, "92.00"),
        (11.0, 0.0, "0"),
    ] {
        let got = hover_value(&hovers, &format!("θr = {tr:.2}°, φr = {label}°"));
        let g = Geometry::new(30.0, 0.0, tr, pr).unwrap();
        let want = truth().eval(&g, 546.1, Polarization::Unpolarized).unwrap();
        assert!(
            (got / want - 1.0).abs() < 0.05,
            "({tr}, {pr}): {got} vs {want}"
        );
    }
    // A click on the disc is the direction under it.
    let d = disc.unwrap();
    let (x, y) = d.pixel(31.0, 180.0);
    let (t, p) = ex.direction_under(x, y).unwrap();
    assert!((t - 31.0).abs() < 1e-9 && (p - 180.0).abs() < 1e-9);
    // Another θi draws another image.
    let (other, _, _) = ex
        .draw_hemisphere_on(&root, &hemi(h, 60.0, "data", "disc"), 1.0)
        .unwrap();
    let a = hover_value(&hovers, "θr = 61.00°, φr = 180.0°");
    let b = hover_value(&other, "θr = 61.00°, φr = 180.0°");
    // θr = 61° on the specular side: near the peak at θi = 60°, not at 30°.
    let g = |ti: f64| {
        let g = Geometry::new(ti, 0.0, 61.0, 180.0).unwrap();
        truth().eval(&g, 546.1, Polarization::Unpolarized).unwrap()
    };
    assert!((a / g(30.0) - 1.0).abs() < 0.05 && (b / g(60.0) - 1.0).abs() < 0.05);
    assert!(b > 1.5 * a, "{a} vs {b}");
    // The lobe draws the same values; a residual without a fit says what to run.
    ex.draw_hemisphere_on(&root, &hemi(h, 30.0, "data", "lobe"), 1.0)
        .unwrap();
    let e = ex
        .draw_hemisphere_on(&root, &hemi(h, 30.0, "residual", "disc"), 1.0)
        .unwrap_err();
    assert!(e.contains("no material fit yet"), "{e}");
}

#[test]
fn bad_hemisphere_views_say_what_is_wrong() {
    let e = HemisphereView::build(
        0,
        "a",
        "s",
        (1550.0, 30.0),
        "both",
        "disc",
        (0.0, 0.0),
        false,
    )
    .unwrap_err();
    assert!(
        e.contains("show \"both\" is not one of data, model, residual"),
        "{e}"
    );
    let e = HemisphereView::build(
        0,
        "a",
        "s",
        (1550.0, 95.0),
        "data",
        "disc",
        (0.0, 0.0),
        false,
    )
    .unwrap_err();
    assert!(e.contains("θi must be in [0, 90)"), "{e}");
    let (ex, h) = merl_explorer();
    let v = HemisphereView::build(
        h,
        "x",
        "s",
        (1550.0, 30.0),
        "data",
        "disc",
        (0.0, 0.0),
        false,
    )
    .unwrap();
    let e = ex.hemisphere_chart(&v).unwrap_err();
    assert!(e.contains("λ 1550 nm is not a MERL channel"), "{e}");
}

#[test]
fn a_plane_slice_goes_to_the_curve_view_with_its_azimuth() {
    let (mut ex, h) = merl_explorer();
    let v = hemi(h, 30.0, "data", "disc");
    let s = ex.add_plane_slice(&v, 60.0).unwrap();
    let ds = ex.dataset(s).unwrap();
    assert_eq!(ds.curve_count(), 1);
    // θr = +40° is φr = 60°; θr = −40° is φr = 240°: φr − φi as an isotropic surface has it.
    for p in ds.points().filter(|p| p.theta_r_deg.abs() == 40.0) {
        let phi = if p.theta_r_deg > 0.0 { 60.0 } else { 240.0 };
        let g = Geometry::new(30.0, 0.0, 40.0, phi).unwrap();
        let want = truth().eval(&g, 546.1, Polarization::Unpolarized).unwrap();
        assert!((p.brdf / want - 1.0).abs() < 0.05, "{p:?} vs {want}");
        assert_eq!(p.phi_i_deg, 120.0);
    }
    let (drawn, _) = draw(&ex, &view("curves", s));
    assert_eq!(drawn.series, 1);
}

#[test]
fn a_merl_material_fit_recovers_the_truth_and_exports_what_the_cli_writes() {
    let (mut ex, h) = merl_explorer();
    let input = ex
        .material_input_of(h, "synthetic", "unpolarized", 546.1)
        .unwrap();
    // 8 θi × 30 θr × 60 φr, but for the few grazing cells the grid has no value for.
    let n = input.points().len();
    assert!(n > 14_000 && n <= 8 * 30 * 60, "{n} points");
    assert!(
        input
            .note()
            .contains(&format!("{n} points ({} without data", 8 * 30 * 60 - n))
    );
    assert!(
        input.note().contains("θi 5°, 15° … 75°"),
        "{}",
        input.note()
    );
    let req: specula_analysis::FitRequest =
        serde_json::from_str(r#"{"models": ["beckmann"], "weighted": false}"#).unwrap();
    let fit = specula_web::work::material_fit_of(input.points(), &req).unwrap();
    // The points are the grid interpolated (trilinear), not the model: near the truth.
    let (m, _) = fit.param("m").unwrap();
    assert!((m / 0.3 - 1.0).abs() < 0.03, "m {m}");
    let (rd, _) = fit.param("rho_d@546.1nm").unwrap();
    assert!((rd / 0.2 - 1.0).abs() < 0.05, "ρd {rd}");
    assert_eq!(fit.per_theta_i.len(), 8);
    // The page's fit is the analysis crate's on the same points (what the CLI calls).
    let (specs, cfg) = req.resolve().unwrap();
    let direct = specula_analysis::fit_material(
        input.points(),
        &specs[0],
        &specula_analysis::MaterialSharing::physical(&specs[0]),
        &cfg,
    )
    .unwrap();
    assert_eq!(direct.report.sse, fit.report.sse);
    ex.set_material(
        h,
        MaterialKept {
            fit: fit.clone(),
            note: input.note(),
            request: req,
        },
    )
    .unwrap();
    // The export reads back as the CLI's document: the same material.
    let doc = ex.material_document(h).unwrap();
    let text = serde_json::to_string_pretty(&doc).unwrap();
    let back: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(back["schema"], "specula-fit-material");
    assert_eq!(back["version"], 1);
    assert_eq!(back["model"], fit.spec.name());
    let mat: specula_analysis::MaterialComparison =
        serde_json::from_value(back["materials"][0].clone()).unwrap();
    assert_eq!(mat.material, fit);
    // The model and the residual now draw; the residual is small where the data are.
    specula_charts::register_embedded_font();
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (900, 600)).into_drawing_area();
    let (hovers, _, _) = ex
        .draw_hemisphere_on(&root, &hemi(h, 30.0, "residual", "disc"), 1.0)
        .unwrap();
    let r = hover_value(&hovers, "θr = 31.00°, φr = 180.0°");
    assert!(r.abs() < 0.05, "log residual {r}");
}

/// A material fit of every valid cell of a channel (the page hands the grid to a worker as a
/// typed array): the points are the cells at their node directions, where the grid holds the
/// truth itself, so the fit recovers it; the points export then says where the points are.
#[test]
fn a_material_fit_of_every_merl_cell_recovers_the_truth() {
    let (mut ex, h) = merl_explorer();
    let input = ex.material_grid_input_of(h, 546.1).unwrap();
    assert_eq!(input.channel(), 1);
    let cells = specula_data::merl::CELLS;
    let mut values = input.clone().take_values();
    assert_eq!(values.len(), 3 * cells);
    // One cell in 40 of the green channel kept (a test in debug builds), the rest missing.
    let mut kept = 0;
    for (i, v) in values[cells..2 * cells].iter_mut().enumerate() {
        if i % 40 != 0 {
            *v = -1.0;
        } else if *v >= 0.0 {
            kept += 1;
        }
    }
    assert!(
        input.note().contains("every valid cell"),
        "{}",
        input.note()
    );
    let req: specula_analysis::FitRequest =
        serde_json::from_str(r#"{"models": ["beckmann"], "weighted": false}"#).unwrap();
    // A channel the grid does not have: an error naming the file and the channel.
    let err = specula_web::work::material_fit_of_merl(values.clone(), 3, &input.name(), &req)
        .unwrap_err();
    assert!(
        err.starts_with(&format!("{}: ", input.name())) && err.contains("found 3"),
        "{err}"
    );
    let fit = specula_web::work::material_fit_of_merl(values, 1, &input.name(), &req).unwrap();
    assert_eq!(fit.n_used, kept);
    assert_eq!(fit.sample, "synthetic");
    // The node directions have a θi each: the residuals per θi come in 1° bins, every
    // point counted once.
    assert!(
        fit.per_theta_i.len() <= 90,
        "{} rows",
        fit.per_theta_i.len()
    );
    assert!(fit.per_theta_i.iter().all(|s| s.at == s.at.round()));
    assert_eq!(fit.per_theta_i.iter().map(|s| s.n).sum::<usize>(), kept);
    for (name, truth) in [
        ("m", 0.3),
        ("rho_d@546.1nm", 0.2),
        ("rho_s@546.1nm", 1.0),
        ("n@546.1nm", 1.5),
    ] {
        let (v, _) = fit.param(name).unwrap();
        assert!((v / truth - 1.0).abs() < 1e-6, "{name} {v} vs {truth}");
    }
    ex.set_material(
        h,
        MaterialKept {
            fit,
            note: input.note(),
            request: req,
        },
    )
    .unwrap();
    let err = ex.material_points_of(h).unwrap_err();
    assert!(err.contains("the file itself is its points"), "{err}");
    // Not a MERL channel, not a MERL file: named.
    assert!(
        ex.material_grid_input_of(h, 1550.0)
            .unwrap_err()
            .contains("not a MERL channel")
    );
}

#[test]
fn a_material_fits_points_export_reads_back_as_the_same_points() {
    let (mut ex, h) = merl_explorer();
    let input = ex
        .take_material_input(h, "synthetic", "unpolarized", 435.8)
        .unwrap();
    let ds = ex.material_points_of(h).unwrap();
    let mut csv = Vec::new();
    specula_data::write(ds, specula_data::Format::Csv, &mut csv).unwrap();
    let back = specula_data::read_bytes(
        &csv,
        "points.csv",
        None,
        &specula_data::ReadOptions::default(),
    )
    .unwrap()
    .dataset;
    // What `specula fit --material` takes from the file: the page's points, bit for bit.
    let (pts, dropped) = specula_analysis::MaterialPoints::from_dataset(
        &back,
        0,
        &specula_data::Selection::default(),
        &specula_analysis::PointFilter::default(),
    )
    .unwrap();
    assert_eq!(dropped, 0);
    assert_eq!(&pts, input.points());
    assert!(pts.lambda_nm.iter().all(|l| *l == 435.8));
}

#[test]
fn a_click_picks_the_cell_it_falls_in() {
    use specula_web::explorer::hemisphere_cell;
    assert_eq!(hemisphere_cell(40.3, 60.9), (41.0, 60.0));
    assert_eq!(hemisphere_cell(0.2, 358.5), (1.0, 0.0));
    assert_eq!(hemisphere_cell(90.0, 181.9), (89.0, 180.0));
}
