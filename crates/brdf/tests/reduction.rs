//! The measurement equation, Eq. (1), against a hand computation, and its typed errors.

use specula_brdf::{BrdfError, Eq1Reference, reduce_eq1};

#[test]
fn hand_computed_reduction() {
    // L_r = 3.7, L_o = 1250, L_dark = 0.2, Ω_r = 2.5e-4 sr, θi = 40°:
    // f = 3.5 / (1249.8 · 2.5e-4 · 0.76604444) = 3.5 / 0.23935258 = 14.622901 sr⁻¹.
    let f = reduce_eq1(3.7, 1250.0, 0.2, 2.5e-4, 40.0).unwrap();
    assert!((f - 14.622_901).abs() < 1e-5, "{f}");
    let r = Eq1Reference::new(1250.0, 0.2, 2.5e-4).unwrap();
    assert_eq!(r.brdf(3.7, 40.0).unwrap(), f);
    // Below the dark level: a small negative reading is data, not an error.
    assert!(r.brdf(0.1, 40.0).unwrap() < 0.0);
}

#[test]
fn typed_errors() {
    let e = reduce_eq1(1.0, 10.0, 0.0, 0.0, 10.0).unwrap_err();
    assert!(
        matches!(
            e,
            BrdfError::InvalidParameter {
                name: "omega_r_sr",
                ..
            }
        ),
        "{e}"
    );
    let e = reduce_eq1(1.0, 10.0, 0.0, -1e-3, 10.0).unwrap_err();
    assert!(matches!(
        e,
        BrdfError::InvalidParameter {
            name: "omega_r_sr",
            ..
        }
    ));
    let e = reduce_eq1(1.0, 0.5, 0.5, 1e-3, 10.0).unwrap_err();
    assert!(
        matches!(e, BrdfError::InvalidParameter { name: "l_o", .. }),
        "{e}"
    );
    let e = reduce_eq1(1.0, 10.0, 0.0, 1e-3, 90.0).unwrap_err();
    assert!(matches!(
        e,
        BrdfError::ZenithOutOfRange {
            name: "theta_i_deg",
            ..
        }
    ));
    let e = reduce_eq1(1.0, 10.0, 0.0, 1e-3, -95.0).unwrap_err();
    assert!(matches!(e, BrdfError::ZenithOutOfRange { .. }));
    assert!(reduce_eq1(f64::NAN, 10.0, 0.0, 1e-3, 10.0).is_err());
    assert!(reduce_eq1(1.0, f64::NAN, 0.0, 1e-3, 10.0).is_err());
    assert!(Eq1Reference::new(1.0, 2.0, 1e-3).is_err());
}
