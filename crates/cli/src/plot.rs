//! `specula plot`: the paper's figures (PNG or SVG). specula-figures assembles each figure
//! (`View::Paper`: which curves, maps and fits, in which panels — see its `paper` module);
//! this file reads the data, checks the selection and draws the scene with specula-charts
//! on plotters' bitmap or SVG backend, with text in the embedded DejaVu Sans, so no system
//! font is needed.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use specula_charts::{Chart, draw_chart};
use specula_data::{Dataset, SampleIdx};
use specula_figures::{Data, PaperView, View, paper_size_px, paper_theme, scene};

use crate::commands::load;
use crate::{CliError, PlotArgs};

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("drawing failed: {e:?}")
}

/// The samples to draw.
fn samples(ds: &Dataset, only: Option<&str>, file: &Path) -> Result<Vec<SampleIdx>, CliError> {
    match only {
        None => Ok(ds.samples_present()),
        Some(id) => ds.sample_by_id(id).map(|i| vec![i]).ok_or_else(|| {
            let ids: Vec<String> = ds
                .samples_present()
                .iter()
                .map(|&i| ds.samples()[i as usize].id.clone())
                .collect();
            CliError::Input(format!(
                "{}: no sample {id:?} (samples in the file: {})",
                file.display(),
                crate::input::abbreviate(&ids)
            ))
        }),
    }
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, chart: &Chart) -> Result<(), String> {
    // Each chart fills its area with the theme's background first.
    draw_chart(root, &paper_theme(), chart)?;
    root.present().map_err(err)
}

pub fn plot(a: &PlotArgs) -> Result<(), CliError> {
    specula_charts::register_embedded_font();
    let ext = a
        .out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    if ext != "png" && ext != "svg" {
        return Err(CliError::Input(format!(
            "{}: the output must be .png or .svg",
            a.out.display()
        )));
    }
    let ds = load(&a.file, &a.read, a.wavelength)?;
    let samples = samples(&ds, a.read.sample.as_deref(), &a.file)?;
    let view = View::Paper(PaperView {
        figure: a.figure,
        samples: samples
            .iter()
            .map(|&i| ds.samples()[i as usize].id.clone())
            .collect(),
        lambda_nm: a.wavelength,
        theta_i_deg: a.read.theta_i,
    });
    let failed = |e: String| CliError::Internal(format!("{}: {e}", a.out.display()));
    let scene = scene(&view, &Data::of(&ds), &paper_theme()).map_err(failed)?;
    for note in &scene.drawn.notes {
        eprintln!("{note}");
    }
    let size = paper_size_px(a.figure);
    let res = if ext == "png" {
        draw(
            &BitMapBackend::new(&a.out, size).into_drawing_area(),
            &scene.chart,
        )
    } else {
        draw(
            &SVGBackend::new(&a.out, size).into_drawing_area(),
            &scene.chart,
        )
    };
    res.map_err(failed)?;
    eprintln!("{}: figure {} written", a.out.display(), a.figure);
    Ok(())
}
