//! Optical constants of aluminium: the Lorentz–Drude model of Rakić et al. (1998) and a
//! tabulated spectrum with interpolation.
//!
//! **Source.** A. D. Rakić, A. B. Djurišić, J. M. Elazar and M. L. Majewski, "Optical
//! properties of metallic films for vertical-cavity optoelectronic devices", Appl. Opt. 37(22),
//! 5271–5283 (1998), doi:10.1364/AO.37.005271 — Lorentz–Drude (LD) parameters for Al
//! (their Tables 1 and 2). The same model is tabulated by the refractiveindex.info database
//! (`database/data/main/Al/nk/Rakic-LD.yml`), whose values at 1.2010, 1.5536, 2.0096 and
//! 2.3924 µm this crate's tests reproduce to 4e-5 relative.
//!
//! The LD dielectric function (Rakić 1998, Eqs. 2–4), photon energy ħω in eV:
//!
//! ```text
//! ε(ω) = 1 − f0 ωp² / (ω (ω + iΓ0)) + Σ_j f_j ωp² / (ω_j² − ω² − iωΓ_j),   n + ik = √ε
//! ```
//!
//! with the time convention e^{−iωt}, so Im ε > 0 and k > 0 for an absorbing medium.
//!
//! [`AL_RAKIC_1998`] tabulates n, k every 10 nm from 1000 to 2600 nm. Its rows were computed
//! once, offline, from the LD formula above with Rakić's published Al parameters
//! ([`AL_RAKIC_LD`]) and hc = 1239.841984 eV·nm, and are pasted here as constants; it is a
//! tabulation of Rakić's model, cited as such. [`aluminium_rakic_table`] interpolates it with a
//! four-point (cubic Lagrange) stencil: linear interpolation would be in error by up to
//! 2.6e-4 in n near 1000 nm (the interband absorption of Al near 1.5 eV curves n(λ)); the
//! cubic stencil is within 1e-6 of the formula everywhere in the table.

use crate::error::{self, BrdfError};
use num_complex::Complex64;

/// hc in eV·nm (CODATA 2018: h c = 1.239 841 984… µm·eV).
pub const HC_EV_NM: f64 = 1_239.841_984;

/// One Lorentz oscillator of the LD model: strength f_j, damping Γ_j (eV), resonance ω_j (eV).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Oscillator {
    /// Oscillator strength f_j.
    pub f: f64,
    /// Damping Γ_j in eV.
    pub gamma_ev: f64,
    /// Resonance energy ω_j in eV.
    pub omega_ev: f64,
}

/// A Lorentz–Drude model: plasma energy, Drude term (f0, Γ0) and Lorentz oscillators.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LorentzDrude {
    /// Plasma energy ħωp in eV.
    pub omega_p_ev: f64,
    /// Drude (intraband) strength f0.
    pub f0: f64,
    /// Drude damping Γ0 in eV.
    pub gamma0_ev: f64,
    /// Interband oscillators.
    pub oscillators: [Oscillator; 4],
}

/// Rakić et al. (1998) LD parameters for aluminium (Tables 1 and 2 of the paper):
/// ωp = 14.98 eV, f0 = 0.523, Γ0 = 0.047 eV; oscillators
/// (f, Γ, ω) = (0.227, 0.333, 0.162), (0.050, 0.312, 1.544), (0.166, 1.351, 1.808),
/// (0.030, 3.382, 3.473) (Γ and ω in eV).
pub const AL_RAKIC_LD: LorentzDrude = LorentzDrude {
    omega_p_ev: 14.98,
    f0: 0.523,
    gamma0_ev: 0.047,
    oscillators: [
        Oscillator {
            f: 0.227,
            gamma_ev: 0.333,
            omega_ev: 0.162,
        },
        Oscillator {
            f: 0.050,
            gamma_ev: 0.312,
            omega_ev: 1.544,
        },
        Oscillator {
            f: 0.166,
            gamma_ev: 1.351,
            omega_ev: 1.808,
        },
        Oscillator {
            f: 0.030,
            gamma_ev: 3.382,
            omega_ev: 3.473,
        },
    ],
};

impl LorentzDrude {
    /// The relative permittivity ε(ω) at photon energy `omega_ev` (Rakić 1998, Eqs. 2–4).
    pub fn epsilon(&self, omega_ev: f64) -> Complex64 {
        let w = omega_ev;
        let wp2 = self.omega_p_ev * self.omega_p_ev;
        let drude = self.f0 * wp2 / (Complex64::new(w, 0.0) * Complex64::new(w, self.gamma0_ev));
        let mut eps = Complex64::new(1.0, 0.0) - drude;
        for o in &self.oscillators {
            eps += o.f * wp2 / Complex64::new(o.omega_ev * o.omega_ev - w * w, -w * o.gamma_ev);
        }
        eps
    }

    /// The complex index n + ik = √ε at wavelength `lambda_nm` (ħω = hc/λ).
    pub fn index(&self, lambda_nm: f64) -> Complex64 {
        crate::fresnel::csqrt(self.epsilon(HC_EV_NM / lambda_nm))
    }
}

/// Wavelength range, in nm, over which this crate offers the LD formula for Al
/// ([`aluminium_rakic_ld`]): 200 nm to 5 µm.
pub const AL_RAKIC_LD_RANGE_NM: (f64, f64) = (200.0, 5000.0);

/// n + ik of aluminium at `lambda_nm` from the Rakić (1998) LD formula, for
/// λ ∈ [200, 5000] nm ([`AL_RAKIC_LD_RANGE_NM`]).
pub fn aluminium_rakic_ld(lambda_nm: f64) -> Result<Complex64, BrdfError> {
    let lambda_nm = error::wavelength_nm(lambda_nm)?;
    let (lo, hi) = AL_RAKIC_LD_RANGE_NM;
    if !(lo..=hi).contains(&lambda_nm) {
        return Err(BrdfError::WavelengthOutOfRange {
            source: "Rakic 1998 Lorentz-Drude model of Al",
            lambda_nm,
            min_nm: lo,
            max_nm: hi,
        });
    }
    Ok(AL_RAKIC_LD.index(lambda_nm))
}

/// First wavelength of [`AL_RAKIC_1998`], nm.
pub const AL_RAKIC_1998_START_NM: f64 = 1000.0;
/// Row spacing of [`AL_RAKIC_1998`], nm.
pub const AL_RAKIC_1998_STEP_NM: f64 = 10.0;
/// Last wavelength of [`AL_RAKIC_1998`], nm.
pub const AL_RAKIC_1998_END_NM: f64 = 2600.0;

/// n + ik of aluminium at `lambda_nm` ∈ [1000, 2600] nm, interpolated in the tabulated
/// spectrum [`AL_RAKIC_1998`] (four-point cubic Lagrange on the uniform grid; the end
/// intervals use the one-sided stencil). Reproduces the rows exactly at the nodes.
pub fn aluminium_rakic_table(lambda_nm: f64) -> Result<Complex64, BrdfError> {
    let lambda_nm = error::wavelength_nm(lambda_nm)?;
    if !(AL_RAKIC_1998_START_NM..=AL_RAKIC_1998_END_NM).contains(&lambda_nm) {
        return Err(BrdfError::WavelengthOutOfRange {
            source: "AL_RAKIC_1998 table",
            lambda_nm,
            min_nm: AL_RAKIC_1998_START_NM,
            max_nm: AL_RAKIC_1998_END_NM,
        });
    }
    let (n, k) = interpolate_uniform(
        &AL_RAKIC_1998,
        AL_RAKIC_1998_START_NM,
        AL_RAKIC_1998_STEP_NM,
        lambda_nm,
    );
    Ok(Complex64::new(n, k))
}

/// Four-point Lagrange interpolation of columns 1 and 2 of a table with uniform spacing `step`
/// in column 0 starting at `start`. `x` must lie within the table (checked by the caller);
/// the table must have at least 4 rows.
///
/// With t = (x − x₁)/h ∈ [0, 1] between the middle nodes x₁, x₂ of the stencil
/// x₀..x₃, the weights are
/// w₀ = −t(t−1)(t−2)/6, w₁ = (t+1)(t−1)(t−2)/2, w₂ = −(t+1)t(t−2)/2, w₃ = (t+1)t(t−1)/6.
pub(crate) fn interpolate_uniform(
    table: &[(f64, f64, f64)],
    start: f64,
    step: f64,
    x: f64,
) -> (f64, f64) {
    let last = table.len().saturating_sub(1);
    let pos = ((x - start) / step).clamp(0.0, last as f64);
    // Interval index j: x lies in [x_j, x_{j+1}]; the stencil is j−1 ..= j+2, shifted at the ends.
    let j = (pos.floor() as usize).min(last.saturating_sub(1));
    let first = j.saturating_sub(1).min(last.saturating_sub(3));
    let t = pos - (first + 1) as f64;
    let w = [
        -t * (t - 1.0) * (t - 2.0) / 6.0,
        (t + 1.0) * (t - 1.0) * (t - 2.0) / 2.0,
        -(t + 1.0) * t * (t - 2.0) / 2.0,
        (t + 1.0) * t * (t - 1.0) / 6.0,
    ];
    let mut n = 0.0;
    let mut k = 0.0;
    let rows = table.get(first..first + 4).unwrap_or(&[]);
    for (wi, row) in w.iter().zip(rows) {
        n += wi * row.1;
        k += wi * row.2;
    }
    (n, k)
}

/// Aluminium n, k tabulated from Rakić et al. (1998), Appl. Opt. 37, 5271, Lorentz–Drude model
/// (parameters [`AL_RAKIC_LD`]), every 10 nm from 1000 to 2600 nm. Columns: λ (nm), n, k.
#[rustfmt::skip]
pub const AL_RAKIC_1998: [(f64, f64, f64); 161] = [
    (1000.0, 1.4780584, 9.282491),
    (1010.0, 1.4504240, 9.398449),
    (1020.0, 1.4257209, 9.514506),
    (1030.0, 1.4036550, 9.630546),
    (1040.0, 1.3839691, 9.746484),
    (1050.0, 1.3664386, 9.862256),
    (1060.0, 1.3508665, 9.977816),
    (1070.0, 1.3370799, 10.093132),
    (1080.0, 1.3249264, 10.208179),
    (1090.0, 1.3142714, 10.322942),
    (1100.0, 1.3049954, 10.437410),
    (1110.0, 1.2969925, 10.551577),
    (1120.0, 1.2901678, 10.665440),
    (1130.0, 1.2844367, 10.778999),
    (1140.0, 1.2797231, 10.892253),
    (1150.0, 1.2759585, 11.005207),
    (1160.0, 1.2730811, 11.117863),
    (1170.0, 1.2710348, 11.230226),
    (1180.0, 1.2697688, 11.342299),
    (1190.0, 1.2692368, 11.454089),
    (1200.0, 1.2693966, 11.565601),
    (1210.0, 1.2702095, 11.676840),
    (1220.0, 1.2716401, 11.787812),
    (1230.0, 1.2736558, 11.898522),
    (1240.0, 1.2762267, 12.008975),
    (1250.0, 1.2793252, 12.119178),
    (1260.0, 1.2829258, 12.229135),
    (1270.0, 1.2870048, 12.338852),
    (1280.0, 1.2915403, 12.448334),
    (1290.0, 1.2965119, 12.557585),
    (1300.0, 1.3019008, 12.666611),
    (1310.0, 1.3076892, 12.775417),
    (1320.0, 1.3138609, 12.884006),
    (1330.0, 1.3204003, 12.992383),
    (1340.0, 1.3272931, 13.100554),
    (1350.0, 1.3345259, 13.208521),
    (1360.0, 1.3420860, 13.316288),
    (1370.0, 1.3499617, 13.423860),
    (1380.0, 1.3581416, 13.531241),
    (1390.0, 1.3666155, 13.638433),
    (1400.0, 1.3753734, 13.745440),
    (1410.0, 1.3844060, 13.852266),
    (1420.0, 1.3937045, 13.958914),
    (1430.0, 1.4032607, 14.065387),
    (1440.0, 1.4130667, 14.171688),
    (1450.0, 1.4231150, 14.277820),
    (1460.0, 1.4333987, 14.383785),
    (1470.0, 1.4439111, 14.489587),
    (1480.0, 1.4546457, 14.595228),
    (1490.0, 1.4655968, 14.700710),
    (1500.0, 1.4767584, 14.806035),
    (1510.0, 1.4881252, 14.911207),
    (1520.0, 1.4996921, 15.016228),
    (1530.0, 1.5114540, 15.121099),
    (1540.0, 1.5234063, 15.225822),
    (1550.0, 1.5355444, 15.330400),
    (1560.0, 1.5478642, 15.434835),
    (1570.0, 1.5603615, 15.539128),
    (1580.0, 1.5730324, 15.643282),
    (1590.0, 1.5858732, 15.747297),
    (1600.0, 1.5988802, 15.851176),
    (1610.0, 1.6120500, 15.954921),
    (1620.0, 1.6253794, 16.058533),
    (1630.0, 1.6388651, 16.162012),
    (1640.0, 1.6525042, 16.265362),
    (1650.0, 1.6662937, 16.368583),
    (1660.0, 1.6802307, 16.471677),
    (1670.0, 1.6943127, 16.574645),
    (1680.0, 1.7085370, 16.677488),
    (1690.0, 1.7229011, 16.780208),
    (1700.0, 1.7374026, 16.882806),
    (1710.0, 1.7520392, 16.985282),
    (1720.0, 1.7668086, 17.087638),
    (1730.0, 1.7817086, 17.189876),
    (1740.0, 1.7967372, 17.291995),
    (1750.0, 1.8118924, 17.393998),
    (1760.0, 1.8271721, 17.495885),
    (1770.0, 1.8425745, 17.597658),
    (1780.0, 1.8580978, 17.699316),
    (1790.0, 1.8737402, 17.800861),
    (1800.0, 1.8894999, 17.902294),
    (1810.0, 1.9053753, 18.003615),
    (1820.0, 1.9213648, 18.104826),
    (1830.0, 1.9374668, 18.205928),
    (1840.0, 1.9536797, 18.306920),
    (1850.0, 1.9700022, 18.407804),
    (1860.0, 1.9864327, 18.508581),
    (1870.0, 2.0029698, 18.609250),
    (1880.0, 2.0196122, 18.709814),
    (1890.0, 2.0363586, 18.810272),
    (1900.0, 2.0532076, 18.910625),
    (1910.0, 2.0701580, 19.010874),
    (1920.0, 2.0872086, 19.111020),
    (1930.0, 2.1043581, 19.211062),
    (1940.0, 2.1216054, 19.311002),
    (1950.0, 2.1389493, 19.410840),
    (1960.0, 2.1563888, 19.510576),
    (1970.0, 2.1739227, 19.610212),
    (1980.0, 2.1915500, 19.709747),
    (1990.0, 2.2092695, 19.809183),
    (2000.0, 2.2270804, 19.908519),
    (2010.0, 2.2449816, 20.007756),
    (2020.0, 2.2629720, 20.106895),
    (2030.0, 2.2810509, 20.205936),
    (2040.0, 2.2992171, 20.304879),
    (2050.0, 2.3174699, 20.403725),
    (2060.0, 2.3358082, 20.502474),
    (2070.0, 2.3542312, 20.601127),
    (2080.0, 2.3727381, 20.699684),
    (2090.0, 2.3913280, 20.798145),
    (2100.0, 2.4099999, 20.896512),
    (2110.0, 2.4287532, 20.994783),
    (2120.0, 2.4475870, 21.092960),
    (2130.0, 2.4665005, 21.191043),
    (2140.0, 2.4854929, 21.289032),
    (2150.0, 2.5045635, 21.386927),
    (2160.0, 2.5237114, 21.484730),
    (2170.0, 2.5429360, 21.582439),
    (2180.0, 2.5622365, 21.680056),
    (2190.0, 2.5816122, 21.777581),
    (2200.0, 2.6010623, 21.875014),
    (2210.0, 2.6205863, 21.972355),
    (2220.0, 2.6401833, 22.069605),
    (2230.0, 2.6598526, 22.166764),
    (2240.0, 2.6795937, 22.263832),
    (2250.0, 2.6994058, 22.360810),
    (2260.0, 2.7192884, 22.457697),
    (2270.0, 2.7392407, 22.554494),
    (2280.0, 2.7592620, 22.651202),
    (2290.0, 2.7793519, 22.747820),
    (2300.0, 2.7995096, 22.844348),
    (2310.0, 2.8197345, 22.940788),
    (2320.0, 2.8400261, 23.037139),
    (2330.0, 2.8603836, 23.133402),
    (2340.0, 2.8808067, 23.229576),
    (2350.0, 2.9012945, 23.325662),
    (2360.0, 2.9218466, 23.421660),
    (2370.0, 2.9424624, 23.517570),
    (2380.0, 2.9631413, 23.613393),
    (2390.0, 2.9838827, 23.709129),
    (2400.0, 3.0046862, 23.804777),
    (2410.0, 3.0255511, 23.900339),
    (2420.0, 3.0464768, 23.995814),
    (2430.0, 3.0674630, 24.091203),
    (2440.0, 3.0885089, 24.186506),
    (2450.0, 3.1096142, 24.281722),
    (2460.0, 3.1307782, 24.376853),
    (2470.0, 3.1520004, 24.471898),
    (2480.0, 3.1732804, 24.566858),
    (2490.0, 3.1946176, 24.661732),
    (2500.0, 3.2160115, 24.756521),
    (2510.0, 3.2374616, 24.851225),
    (2520.0, 3.2589675, 24.945845),
    (2530.0, 3.2805285, 25.040380),
    (2540.0, 3.3021443, 25.134831),
    (2550.0, 3.3238143, 25.229197),
    (2560.0, 3.3455381, 25.323480),
    (2570.0, 3.3673152, 25.417678),
    (2580.0, 3.3891451, 25.511793),
    (2590.0, 3.4110273, 25.605824),
    (2600.0, 3.4329614, 25.699772),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_uniform_and_matches_formula() {
        for (i, row) in AL_RAKIC_1998.iter().enumerate() {
            let lambda = AL_RAKIC_1998_START_NM + AL_RAKIC_1998_STEP_NM * i as f64;
            assert_eq!(row.0, lambda);
            let nk = AL_RAKIC_LD.index(lambda);
            assert!((nk.re - row.1).abs() < 1e-7 && (nk.im - row.2).abs() < 1e-6);
        }
        assert_eq!(AL_RAKIC_1998[160].0, AL_RAKIC_1998_END_NM);
    }

    #[test]
    fn out_of_range_is_an_error() {
        assert!(aluminium_rakic_table(999.9).is_err());
        assert!(aluminium_rakic_table(2600.1).is_err());
        assert!(aluminium_rakic_table(f64::NAN).is_err());
        assert!(aluminium_rakic_ld(-1.0).is_err());
        assert!(aluminium_rakic_ld(100.0).is_err());
        assert!(aluminium_rakic_table(2600.0).is_ok());
        assert!(aluminium_rakic_table(1000.0).is_ok());
    }
}
