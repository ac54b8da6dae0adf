//! The figure layer against independent expectations: the demo's grid as
//! docs/demo-data.md gives it (θr −88..88°, 2° steps, 1° steps from 20° to 40° at
//! θi = 30°), the charts' axis rules worked by hand, and the JSON the page sends.

use specula_brdf::{Model, Polarization};
use specula_charts::{Chart, CurvesChart, Mark, Theme};
use specula_data::Dataset;
use specula_figures::first_paint::Figure1;
use specula_figures::{At, Data, ExtraModel, MODEL_STEP_DEG, PaperView, View, model_curve, scene};

fn demo() -> Dataset {
    Figure1::default().dataset().unwrap()
}

fn theme() -> Theme {
    Theme::light(1.0)
}

fn curves(chart: &Chart) -> &CurvesChart {
    match chart {
        Chart::Curves(c) => c,
        other => panic!("not curves: {}", other.title()),
    }
}

/// The paper's figure `figure` of `ds`, with its defaults.
fn paper(ds: &Dataset, figure: u8) -> Result<specula_figures::Scene, String> {
    let view = View::Paper(PaperView {
        figure,
        ..PaperView::default()
    });
    scene(&view, &Data::of(ds), &theme())
}

/// θr ≥ 0 of the demo grid at θi = 30°: 0..18 and 42..88 in 2° steps (10 + 24), 20..40
/// in 1° steps (21).
const THETA_R_GE_0: usize = 55;

#[test]
fn fig1_has_the_four_samples_s_and_p_at_30_deg_and_1550_nm() {
    let ds = demo();
    let sc = paper(&ds, 1).unwrap();
    let Chart::Panels(p) = &sc.chart else {
        panic!("Fig. 1 is two panels")
    };
    assert_eq!(p.title, "Fig. 1 — BRDF vs θr at θi = 30°, λ = 1550 nm");
    assert_eq!((p.rows, p.cols, p.panels.len()), (1, 2, 2));
    for (panel, name) in p.panels.iter().zip(["(a) BRDF^s", "(b) BRDF^p"]) {
        let c = curves(panel.as_ref().unwrap());
        assert_eq!(c.title, name);
        // The paper's axes: θr 0..90°, log BRDF.
        assert_eq!(c.x_range, Some((0.0, 90.0)));
        assert!(c.log_y);
        let ids: Vec<&str> = c
            .series
            .iter()
            .map(|s| s.label.split(' ').next().unwrap())
            .collect();
        assert_eq!(ids, ["1#", "2#", "3#", "4#"]);
        for s in &c.series {
            assert_eq!(s.points.len(), THETA_R_GE_0, "{}", s.label);
            assert!(s.points.iter().all(|p| p.0 >= 0.0 && p.1 > 0.0));
            assert_eq!(s.mark, Mark::Line);
        }
    }
    assert_eq!(sc.drawn.lambda_nm, Some(1550.0));
    assert_eq!(sc.drawn.theta_i_deg, Some(30.0));
    assert_eq!(sc.drawn.series, 8);
    assert_eq!(sc.drawn.points, 8 * THETA_R_GE_0);
}

#[test]
fn the_curves_view_defaults_to_fig1s_geometry_and_the_datas_whole_axis() {
    let ds = demo();
    let sc = scene(&View::Curves(At::default()), &Data::of(&ds), &theme()).unwrap();
    let c = curves(&sc.chart);
    let labels: Vec<&str> = c.series.iter().map(|s| s.label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "1# s", "1# p", "2# s", "2# p", "3# s", "3# p", "4# s", "4# p"
        ]
    );
    for s in &c.series {
        // The whole grid, both sides of the normal: 2° steps from −88° to 88° but 1° from
        // 20° to 40° (89 + 10 more).
        assert_eq!(s.points.len(), 99, "{}", s.label);
        let want = if s.label.ends_with(" p") {
            Mark::Dashed
        } else {
            Mark::Line
        };
        assert_eq!(s.mark, want);
    }
    // The data rule: −88..88 rounded out to 5° past the margin, within ±90°.
    assert_eq!(c.x_range, Some((-90.0, 90.0)));
    assert_eq!(sc.drawn.theta_r_range_deg, Some((-90.0, 90.0)));
    // The specular (30°) and retro (−30°) directions are marked.
    let mut marks: Vec<f64> = c.x_marks.iter().map(|m| m.x).collect();
    marks.sort_by(f64::total_cmp);
    assert_eq!(marks, [-30.0, 30.0]);
    // A λ and θi off the grid draw the nearest curve.
    let mut at = At::default();
    (at.lambda_nm, at.theta_i_deg) = (1549.0, 31.0);
    let off = scene(&View::Curves(at), &Data::of(&ds), &theme()).unwrap();
    assert_eq!(off.drawn.lambda_nm, Some(1550.0));
    assert_eq!(off.drawn.theta_i_deg, Some(30.0));
}

#[test]
fn the_fit_view_draws_a_model_on_the_one_grid_and_its_log_residuals() {
    let ds = demo();
    let model = Model::beckmann(0.01, 0.5, 0.2, 1.5).unwrap();
    let extra = ExtraModel {
        label: "sliders".into(),
        sample: "2#".into(),
        pol: Polarization::S,
        lambda_nm: 1550.0,
        theta_i_deg: 30.0,
        model: model.clone(),
    };
    let at = At {
        samples: vec!["2#".into()],
        pols: vec!["s".into()],
        ..At::default()
    };
    let data = Data {
        extra: Some(&extra),
        ..Data::of(&ds)
    };
    let sc = scene(&View::Fit(at), &data, &theme()).unwrap();
    let c = curves(&sc.chart);
    assert_eq!(c.series.len(), 2, "measured and the model");
    let (measured, drawn) = (&c.series[0], &c.series[1]);
    assert_eq!(measured.mark, Mark::Markers);
    assert_eq!(
        (drawn.label.as_str(), drawn.mark),
        ("sliders", Mark::Dashed)
    );
    // The model curve: −89.5..89.5 in 0.25° steps (retro-reflection, θr = −30°, is
    // undefined under the paper's normalization and left out).
    assert_eq!(MODEL_STEP_DEG, 0.25);
    assert_eq!(drawn.points.first().unwrap().0, -89.5);
    assert_eq!(drawn.points.last().unwrap().0, 89.5);
    assert!(drawn.points.len() >= 4 * 179 - 1, "{}", drawn.points.len());
    // Residuals ln f_model − ln f at every measured point but retro-reflection.
    let (axis, res) = c.residuals.as_ref().unwrap();
    assert_eq!(axis.name, "ln f_model − ln f");
    let defined: Vec<(f64, f64)> = measured
        .points
        .iter()
        .copied()
        .filter(|p| p.0 != -30.0)
        .collect();
    assert_eq!(defined.len(), 98);
    assert_eq!(res[0].points.len(), defined.len());
    for (&(tr, f), &(tr2, r)) in defined.iter().zip(&res[0].points) {
        let fm = model
            .eval_in_plane(30.0, tr, 1550.0, Polarization::S)
            .unwrap();
        assert_eq!(tr, tr2);
        assert!((r - (fm / f).ln()).abs() < 1e-12, "θr {tr}");
    }
    // On another curve the model is not drawn.
    let other = At {
        samples: vec!["3#".into()],
        ..At::default()
    };
    let sc = scene(&View::Fit(other), &data, &theme()).unwrap();
    assert_eq!(curves(&sc.chart).series.len(), 1);
}

#[test]
fn model_curves_step_a_quarter_degree_from_the_axis_low_end() {
    let m = Model::beckmann(0.01, 0.5, 0.2, 1.5).unwrap();
    let pts = model_curve(&m, 30.0, 1550.0, Polarization::P, (0.0, 90.0));
    // 0, 0.25, …, 89.5: 359 points.
    assert_eq!(pts.len(), 359);
    for (k, &(tr, f)) in pts.iter().enumerate() {
        assert_eq!(tr, 0.25 * k as f64);
        assert_eq!(
            f,
            m.eval_in_plane(30.0, tr, 1550.0, Polarization::P).unwrap()
        );
    }
}

#[test]
fn fig2_shares_one_colour_scale_over_eight_maps() {
    let ds = demo();
    let sc = paper(&ds, 2).unwrap();
    let Chart::Panels(p) = &sc.chart else {
        panic!("Fig. 2 is panels")
    };
    assert_eq!((p.rows, p.cols, p.panels.len()), (2, 4, 8));
    let bar = p.colour_bar.as_ref().unwrap();
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (k, panel) in p.panels.iter().enumerate() {
        let Some(Chart::Map(m)) = panel else {
            panic!("panel {k} is no map")
        };
        assert_eq!(m.v_range, Some(bar.range));
        assert!(
            m.title
                .starts_with(&format!("({})", char::from(b'a' + k as u8)))
        );
        assert!(
            m.title.ends_with(if k < 4 { " s" } else { " p" }),
            "{}",
            m.title
        );
        // One λ (1550 nm) of the slice, θr ≥ 0: one cell per point.
        assert_eq!(m.cells.len(), THETA_R_GE_0);
        for c in &m.cells {
            lo = lo.min(c.v);
            hi = hi.max(c.v);
        }
    }
    assert_eq!(bar.range, (lo, hi));
    assert_eq!(sc.drawn.lambda_nm, None);
}

#[test]
fn a_paper_figure_outside_1_to_5_is_an_error() {
    let e = paper(&demo(), 7).unwrap_err();
    assert_eq!(e, "no figure 7 (1–5)");
}

#[test]
fn views_round_trip_through_serde() {
    let views = [
        View::Curves(At {
            samples: vec!["1#".into()],
            pols: vec!["p".into()],
            lambda_nm: 1200.0,
            theta_i_deg: 10.0,
            theta_r_range_deg: Some((0.0, 90.0)),
        }),
        View::of_kind("map").unwrap(),
        View::of_kind("family").unwrap(),
        View::of_kind("fit").unwrap(),
        View::of_kind("spectra").unwrap(),
        View::of_kind("polar").unwrap(),
        View::Paper(PaperView {
            figure: 5,
            samples: vec!["4#".into()],
            lambda_nm: Some(1500.0),
            theta_i_deg: None,
        }),
    ];
    for v in views {
        let json = serde_json::to_string(&v).unwrap();
        let back: View = serde_json::from_str(&json).unwrap();
        assert_eq!(back, v, "{json}");
    }
}

#[test]
fn the_pages_json_reads_as_its_view() {
    // As the page sends it: every field for every kind, integers for λ and θi.
    let page = r#"{"kind":"spectra","samples":["2#"],"pols":["s"],"lambda_nm":1550,
        "theta_i_deg":30,"param":"rho_s","dark":true,"overlay":null}"#;
    let v: View = serde_json::from_str(page).unwrap();
    let View::Spectra(s) = &v else {
        panic!("{v:?}")
    };
    assert_eq!(s.param, "rho_s");
    assert_eq!(s.at.samples, ["2#"]);
    assert_eq!((s.at.lambda_nm, s.at.theta_i_deg), (1550.0, 30.0));
    // Missing fields take the defaults: every sample and analyzer at 1550 nm, 30°.
    let v: View = serde_json::from_str(r#"{"kind":"curves"}"#).unwrap();
    assert_eq!(v, View::Curves(At::default()));
    assert_eq!(
        (At::default().lambda_nm, At::default().theta_i_deg),
        (1550.0, 30.0)
    );
}

#[test]
fn an_unknown_view_kind_is_an_error_naming_the_valid_ones() {
    let e = serde_json::from_str::<View>(r#"{"kind":"histogram"}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown variant `histogram`"), "{e}");
    for kind in [
        "curves", "map", "family", "fit", "spectra", "polar", "paper",
    ] {
        assert!(e.contains(&format!("`{kind}`")), "{e}");
    }
    let e = serde_json::from_str::<View>(r#"{"samples":[]}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing field `kind`"), "{e}");
    assert!(
        View::of_kind("histogram")
            .unwrap_err()
            .contains("curves, map")
    );
}
