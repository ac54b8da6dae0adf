//! MERL `.binary` files: read a full-size (34 992 012-byte) synthetic file, write it, and
//! what the alternatives cost — one channel as dataset rows, an in-plane slice, a 90 × 360
//! hemisphere image. No real MERL file is on this machine: the file is a Lambertian + Phong
//! grid generated in memory. Run: `cargo bench -p specula-data --bench merl`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use specula_data::Sample;
use specula_data::merl::{MerlGrid, MerlInterp, read_merl, write_merl};
use specula_data::resample::{MerlChannel, hemisphere_image, in_plane_slice, merl_to_dataset};
use specula_data::{Polarization, resample::SliceLabel};
use std::f64::consts::PI;
use std::hint::black_box;
use std::time::Instant;

fn synthetic() -> MerlGrid {
    MerlGrid::from_fn(|_, a| {
        let d = |t: f64, p: f64| {
            let (st, ct) = t.to_radians().sin_cos();
            let (sp, cp) = p.to_radians().sin_cos();
            [st * cp, st * sp, ct]
        };
        let (wi, wo) = (d(a[0], a[1]), d(a[2], a[3]));
        let c = (-wi[0] * wo[0] - wi[1] * wo[1] + wi[2] * wo[2]).max(0.0);
        Some(0.3 / PI + 0.5 * 22.0 / (2.0 * PI) * c.powi(20))
    })
}

/// The process's resident set (Linux `/proc/self/statm`, 4 KiB pages), 0 elsewhere.
fn resident_bytes() -> usize {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1)?.parse::<usize>().ok())
        .map_or(0, |pages| pages * 4096)
}

fn bench(c: &mut Criterion) {
    let grid = synthetic();
    let mut bytes = Vec::new();
    write_merl(&grid, &mut bytes).unwrap();

    // The rows alternative, measured once (it is too slow to repeat): time, rows, curves,
    // and the bytes its columns and curve index take at least.
    let rss0 = resident_bytes();
    let t = Instant::now();
    let ds = merl_to_dataset(&grid, &[0], Sample::new("synthetic")).unwrap();
    let secs = t.elapsed().as_secs_f64();
    // Columns: sample u16, 6 f64 (θi φi θr φr λ brdf), σ f64, polarization u8; the curve
    // index: a u32 row id per row plus, per curve, its record and hash entry (≥ 64 B).
    let col_bytes = ds.len() * (2 + 7 * 8 + 1 + 4);
    let idx_bytes = ds.curve_count() * 64;
    let rss = resident_bytes().saturating_sub(rss0);
    eprintln!(
        "merl_to_dataset (red): {} rows, {} curves, {:.2} s, ≥ {:.0} MB by count, \
         resident set +{:.0} MB",
        ds.len(),
        ds.curve_count(),
        secs,
        (col_bytes + idx_bytes) as f64 / 1e6,
        rss as f64 / 1e6
    );
    drop(ds);

    let mut g = c.benchmark_group("merl");
    g.sample_size(20);
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("read_full_file", |b| {
        b.iter(|| read_merl(black_box(&bytes), "synthetic.binary").unwrap())
    });
    g.bench_function("write_full_file", |b| {
        b.iter(|| {
            let mut out = Vec::with_capacity(bytes.len());
            write_merl(black_box(&grid), &mut out).unwrap();
            out
        })
    });
    g.throughput(Throughput::Elements(1));
    let src = MerlChannel {
        grid: &grid,
        channel: 0,
        interp: MerlInterp::Linear,
    };
    let trs: Vec<f64> = (-89..=89).map(f64::from).collect();
    let label = SliceLabel {
        sample: Sample::new("synthetic"),
        lambda_nm: 700.0,
        polarization: Polarization::Unpolarized,
    };
    g.bench_function("in_plane_slice_179", |b| {
        b.iter(|| in_plane_slice(&src, black_box(30.0), &trs, &label).unwrap())
    });
    let rows: Vec<f64> = (0..90).map(f64::from).collect();
    let cols: Vec<f64> = (0..360).map(f64::from).collect();
    g.bench_function("hemisphere_image_90x360", |b| {
        b.iter(|| hemisphere_image(&src, black_box(30.0), &rows, &cols).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
