//! Aluminium optical constants against the independent refractiveindex.info values
//! (Rakic-LD table), through both the LD formula and the tabulated spectrum.

use specula_brdf::optical_constants::{AL_RAKIC_LD, HC_EV_NM};
use specula_brdf::{AL_RAKIC_1998, Index, aluminium_rakic_ld, aluminium_rakic_table};

/// refractiveindex.info, database/data/main/Al/nk/Rakic-LD.yml: (λ µm, n, k).
const REFERENCE: [(f64, f64, f64); 4] = [
    (1.2010, 1.2695, 11.577),
    (1.5536, 1.5399, 15.368),
    (2.0096, 2.2443, 20.004),
    (2.3924, 2.9888, 23.732),
];

#[test]
fn ld_formula_matches_reference() {
    for (l_um, n, k) in REFERENCE {
        let nk = aluminium_rakic_ld(l_um * 1000.0).unwrap();
        assert!(
            (nk.re / n - 1.0).abs() < 1e-4,
            "{l_um} µm: n {} vs {n}",
            nk.re
        );
        assert!(
            (nk.im / k - 1.0).abs() < 1e-4,
            "{l_um} µm: k {} vs {k}",
            nk.im
        );
    }
}

#[test]
fn table_interpolation_matches_reference() {
    // None of the reference wavelengths is a table node, so this tests the interpolation.
    for (l_um, n, k) in REFERENCE {
        let nk = aluminium_rakic_table(l_um * 1000.0).unwrap();
        assert!(
            (nk.re / n - 1.0).abs() < 1e-4,
            "{l_um} µm: n {} vs {n}",
            nk.re
        );
        assert!(
            (nk.im / k - 1.0).abs() < 1e-4,
            "{l_um} µm: k {} vs {k}",
            nk.im
        );
        let via_index = Index::AluminiumRakic.at(l_um * 1000.0).unwrap();
        assert_eq!(via_index, nk);
    }
}

#[test]
fn interpolation_between_rows() {
    // At the nodes the rows come back exactly.
    for row in AL_RAKIC_1998.iter().step_by(7) {
        let nk = aluminium_rakic_table(row.0).unwrap();
        assert_eq!((nk.re, nk.im), (row.1, row.2));
    }
    // Between nodes the interpolant lies between its neighbours where the data are monotone,
    // and agrees with the LD formula (which generated the rows) to 2e-6 relative everywhere,
    // including the end intervals and the strongly curved region near 1000 nm.
    let mut lambda = 1000.0;
    while lambda <= 2600.0 {
        let t = aluminium_rakic_table(lambda).unwrap();
        let f = AL_RAKIC_LD.index(lambda);
        assert!(
            (t.re / f.re - 1.0).abs() < 2e-6,
            "{lambda}: n {} vs {}",
            t.re,
            f.re
        );
        assert!(
            (t.im / f.im - 1.0).abs() < 2e-6,
            "{lambda}: k {} vs {}",
            t.im,
            f.im
        );
        lambda += 3.7;
    }
    let mid = aluminium_rakic_table(2005.0).unwrap();
    let (lo, hi) = (AL_RAKIC_1998[100], AL_RAKIC_1998[101]);
    assert_eq!(lo.0, 2000.0);
    assert!(mid.re > lo.1 && mid.re < hi.1 && mid.im > lo.2 && mid.im < hi.2);
}

#[test]
fn photon_energy_constant() {
    // 1550 nm ↔ 0.79990 eV.
    assert!((HC_EV_NM / 1550.0 - 0.799_898).abs() < 1e-6);
}

#[test]
fn table_range_is_enforced() {
    assert!(Index::AluminiumRakic.at(900.0).is_err());
    assert!(Index::AluminiumRakic.at(-5.0).is_err());
    assert!(Index::AluminiumRakicLd.at(300.0).is_ok());
    assert!(Index::AluminiumRakicLd.at(5000.0).is_ok());
    assert!(Index::AluminiumRakicLd.at(6000.0).is_err());
}
