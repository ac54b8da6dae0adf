//! Which model to fit: [`ModelSpec`] (distribution family, normalization, Fresnel index,
//! shadowing), the default parameter bounds, and the allocation-free map from the flat
//! parameter vector to [`ModelParams`].

use serde::{Deserialize, Serialize};
use specula_brdf::{Distribution, Index, Lobe, ModelParams, Normalization, Shadowing};

/// The facet-distribution family of a model: one lobe, or a two- or three-lobe mixture (the
/// paper's "multi-model combination"), each lobe with its own ρs and m.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// One lobe with this distribution.
    Single(Distribution),
    /// Two lobes: a narrow first lobe and a broad second lobe.
    Mix(Distribution, Distribution),
    /// Three lobes (ρs, m; ρs2, m2; ρs3, m3), narrow to broad in the starting values.
    Triple(Distribution, Distribution, Distribution),
}

/// How the refractive index in the Fresnel factor is modelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FresnelSpec {
    /// A real index n, fitted (the paper's fourth parameter).
    RealN,
    /// A complex index n + ik, both fitted.
    ComplexNk,
    /// Aluminium from the Rakić (1998) table at the curve's wavelength; nothing fitted.
    AluminiumRakic,
}

impl FresnelSpec {
    /// `"n"`, `"nk"`, `"al-rakic"`: the name of its [`crate::FresnelChoice`].
    pub fn name(&self) -> &'static str {
        use crate::Choice;
        crate::FresnelChoice::of(*self).name()
    }
}

/// A model family to fit: everything about a model except its parameter values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ModelSpec {
    /// Distribution(s).
    pub family: Family,
    /// Denominator of the specular lobe.
    pub normalization: Normalization,
    /// Index model.
    pub fresnel: FresnelSpec,
    /// Shadowing/masking.
    pub shadowing: Shadowing,
}

/// A short name for a distribution (the CLI's `--distribution` values): the name of its
/// [`crate::DistributionChoice`], `beckmann`, `paper-exp`, `scatmech-exp`, `ggx`.
pub fn distribution_short_name(d: Distribution) -> &'static str {
    use crate::Choice;
    // `Distribution` is non-exhaustive; a future variant goes by its own name.
    crate::DistributionChoice::of(d).map_or(d.name(), |c| c.name())
}

impl ModelSpec {
    /// The paper's model with `distribution`: one lobe, V-cavity shadowing, the printed
    /// Eq. (2) normalization and a real index n — parameters ρd, ρs, m, n.
    pub fn paper(distribution: Distribution) -> Self {
        Self {
            family: Family::Single(distribution),
            normalization: Normalization::Paper,
            fresnel: FresnelSpec::RealN,
            shadowing: Shadowing::VCavity,
        }
    }

    /// The paper's "multi-model combination": a Beckmann lobe plus a paper-exponential lobe
    /// (otherwise as [`ModelSpec::paper`]) — parameters ρd, ρs, m, ρs2, m2, n.
    pub fn paper_mix() -> Self {
        Self {
            family: Family::Mix(Distribution::Beckmann, Distribution::PaperExponential),
            ..Self::paper(Distribution::Beckmann)
        }
    }

    /// The two distributions the paper compares (its Fig. 5): Beckmann and its exponential.
    pub fn paper_pair() -> [Self; 2] {
        [
            Self::paper(Distribution::Beckmann),
            Self::paper(Distribution::PaperExponential),
        ]
    }

    /// With another normalization.
    #[must_use]
    pub fn with_normalization(mut self, n: Normalization) -> Self {
        self.normalization = n;
        self
    }

    /// With another index model.
    #[must_use]
    pub fn with_fresnel(mut self, f: FresnelSpec) -> Self {
        self.fresnel = f;
        self
    }

    /// The distribution name of the family: `beckmann`, …, `mix(beckmann+paper-exp)` or
    /// `mix(beckmann+ggx+paper-exp)`.
    pub fn family_name(&self) -> String {
        match self.family {
            Family::Single(d) => distribution_short_name(d).to_string(),
            Family::Mix(..) | Family::Triple(..) => {
                let names: Vec<&str> = self
                    .lobe_distributions()
                    .into_iter()
                    .map(distribution_short_name)
                    .collect();
                format!("mix({})", names.join("+"))
            }
        }
    }

    /// A readable, unique name: the family name, followed by `/standard` for the microfacet
    /// normalization, `/nk` or `/al-rakic` for the index, `/<shadowing>` if not V-cavity.
    /// The paper's models are just `beckmann`, `paper-exp`, ….
    pub fn name(&self) -> String {
        let mut s = self.family_name();
        if self.normalization == Normalization::Microfacet {
            s.push_str("/standard");
        }
        if self.fresnel != FresnelSpec::RealN {
            s.push('/');
            s.push_str(self.fresnel.name());
        }
        if self.shadowing != Shadowing::VCavity {
            s.push('/');
            s.push_str(self.shadowing.name());
        }
        s
    }

    /// The distribution of each lobe, in order (one to three).
    pub fn lobe_distributions(&self) -> Vec<Distribution> {
        match self.family {
            Family::Single(d) => vec![d],
            Family::Mix(a, b) => vec![a, b],
            Family::Triple(a, b, c) => vec![a, b, c],
        }
    }

    /// The family of these lobe distributions (one to three; `None` otherwise).
    pub fn family_of(lobes: &[Distribution]) -> Option<Family> {
        match *lobes {
            [a] => Some(Family::Single(a)),
            [a, b] => Some(Family::Mix(a, b)),
            [a, b, c] => Some(Family::Triple(a, b, c)),
            _ => None,
        }
    }

    /// A [`ModelParams`] of this family with placeholder values (ρd = 0.01, ρs = 0.5,
    /// m = 0.2 (m2 = 0.6, m3 = 1.2), n = 2 / n + ik = 1.5 + 15i); [`crate::estimate_start`]
    /// gives values from the data.
    pub fn template(&self) -> ModelParams {
        let d = self.lobe_distributions();
        let (d1, d2, d3) = (d[0], d.get(1).copied(), d.get(2).copied());
        ModelParams {
            rho_d: 0.01,
            lobe: Lobe {
                rho_s: 0.5,
                distribution: d1,
                m: 0.2,
            },
            lobe2: d2.map(|d| Lobe {
                rho_s: 0.2,
                distribution: d,
                m: 0.6,
            }),
            lobe3: d3.map(|d| Lobe {
                rho_s: 0.1,
                distribution: d,
                m: 1.2,
            }),
            index: match self.fresnel {
                FresnelSpec::RealN => Index::Real(2.0),
                FresnelSpec::ComplexNk => Index::Complex { n: 1.5, k: 15.0 },
                FresnelSpec::AluminiumRakic => Index::AluminiumRakic,
            },
            shadowing: self.shadowing,
            normalization: self.normalization,
            coherent: None,
        }
    }
}

/// Lower and upper bound of m (and m2, m3): the open interval (0.005, 2), applied as the
/// closed box [0.005, 2] of the MINUIT transform (a fit that ends on a bound is flagged
/// `at_bound` in its report).
pub const M_BOUNDS: (f64, f64) = (0.005, 2.0);
/// Bounds of a real n (and of the real part of n + ik): [1, 20].
pub const N_BOUNDS: (f64, f64) = (1.0, 20.0);
/// Upper bound of the extinction coefficient k (aluminium has k ≈ 24 at 2.4 µm).
pub const K_MAX: f64 = 200.0;
/// Upper bound of ρd: the Lambertian term ρd/π reflects ∫ (ρd/π) cos θr dω = ρd of the
/// incident flux (its directional-hemispherical reflectance), which energy conservation
/// keeps ≤ 1 (Nicodemus et al., *Geometrical Considerations and Nomenclature for
/// Reflectance*, NBS Monograph 160, 1977). A weighted fit that gives up the wings (the demo's
/// 2#: ρd ≈ 14) ends on this bound, flagged `at_bound`, instead of reporting an albedo of 14.
pub const RHO_D_MAX: f64 = 1.0;
/// Upper bound of ρs, ρs2, ρs3: a documented cap, not a physical bound. Energy conservation
/// bounds the product ρs·F (a lobe reflects at most about ρs·F with the standard
/// normalization, Walter et al. 2007), not ρs: as n → 1, F(0°) → 0 and ρs → ∞ along a valley
/// where only ρs·F(0°) is determined (reported as [`crate::Derived`] `rho_s_f0`). At
/// ρs = 1000 and ρs·F(0°) ≤ 1, F(0°) ≤ 10⁻³, i.e. n ≤ 1.065, already inside the `index`
/// warning's n − 1 < 0.05 region in practice (ρs·F(0°) of the curves seen is 0.01–0.1): the
/// cap ends the valley where n is not determined anyway, and a fit on it says so (`at_bound`).
pub const RHO_S_MAX: f64 = 1000.0;

/// Every flat parameter name a model can have (the union of [`ModelParams::param_names`]),
/// the names [`ParamLimits`] and [`default_bounds`] take.
pub const PARAM_NAMES: [&str; 10] = [
    "rho_d",
    "rho_s",
    "m",
    "rho_s2",
    "m2",
    "rho_s3",
    "m3",
    "n",
    "k",
    "rms_height_nm",
];

/// The default bounds of a flat parameter by name (see [`ModelParams::param_names`]):
/// ρd ∈ [0, 1] ([`RHO_D_MAX`]); ρs, ρs2, ρs3 ∈ [0, 1000] ([`RHO_S_MAX`]); m, m2, m3 ∈
/// [0.005, 2]; n ∈ [1, 20]; k ∈ [0, 200]; rms height ≥ 0. `None` for an unknown name.
pub fn default_bounds(name: &str) -> Option<(f64, f64)> {
    match name {
        "rho_d" => Some((0.0, RHO_D_MAX)),
        "rho_s" | "rho_s2" | "rho_s3" => Some((0.0, RHO_S_MAX)),
        "rms_height_nm" => Some((0.0, f64::INFINITY)),
        "m" | "m2" | "m3" => Some(M_BOUNDS),
        "n" => Some(N_BOUNDS),
        "k" => Some((0.0, K_MAX)),
        _ => None,
    }
}

/// A user's limit on one parameter: tighter (or wider) bounds than [`default_bounds`], or a
/// value it is held at.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Limit {
    /// Lower bound (replaces the default one).
    pub min: Option<f64>,
    /// Upper bound (replaces the default one).
    pub max: Option<f64>,
    /// Hold the parameter at this value (not fitted: no standard error, not counted free).
    pub fixed: Option<f64>,
}

/// Limits by parameter name (the names of [`ModelParams::param_names`]). A limit on a
/// parameter the model does not have is ignored.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ParamLimits {
    pub rho_d: Limit,
    pub rho_s: Limit,
    pub m: Limit,
    pub rho_s2: Limit,
    pub m2: Limit,
    pub rho_s3: Limit,
    pub m3: Limit,
    pub n: Limit,
    pub k: Limit,
    pub rms_height_nm: Limit,
}

impl ParamLimits {
    /// The limit of parameter `name`.
    pub fn get(&self, name: &str) -> Limit {
        match name {
            "rho_d" => self.rho_d,
            "rho_s" => self.rho_s,
            "m" => self.m,
            "rho_s2" => self.rho_s2,
            "m2" => self.m2,
            "rho_s3" => self.rho_s3,
            "m3" => self.m3,
            "n" => self.n,
            "k" => self.k,
            "rms_height_nm" => self.rms_height_nm,
            _ => Limit::default(),
        }
    }

    /// The limit of parameter `name` to change (`None` for a name not in [`PARAM_NAMES`]).
    pub fn get_mut(&mut self, name: &str) -> Option<&mut Limit> {
        Some(match name {
            "rho_d" => &mut self.rho_d,
            "rho_s" => &mut self.rho_s,
            "m" => &mut self.m,
            "rho_s2" => &mut self.rho_s2,
            "m2" => &mut self.m2,
            "rho_s3" => &mut self.rho_s3,
            "m3" => &mut self.m3,
            "n" => &mut self.n,
            "k" => &mut self.k,
            "rms_height_nm" => &mut self.rms_height_nm,
            _ => return None,
        })
    }

    /// The bounds of `name`: the default ones with the user's min and max in their place.
    ///
    /// # Errors
    /// A message when the bounds are empty (min ≥ max), not numbers, or leave the
    /// parameter's physical domain (ρ, k ≥ 0; m > 0; n ≥ 1), or a fixed value is outside
    /// them.
    pub fn bounds(&self, name: &str) -> Result<(f64, f64), String> {
        let (dlo, dhi) = default_bounds(name).unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
        let l = self.get(name);
        let lo = l.min.unwrap_or(dlo);
        let hi = l.max.unwrap_or(dhi);
        let domain_lo = match name {
            "m" | "m2" | "m3" => 1e-6,
            "n" => 1.0,
            _ => dlo,
        };
        if lo.is_nan() || hi.is_nan() || lo >= hi {
            return Err(format!("{name}: the bounds [{lo}, {hi}] are empty"));
        }
        if lo < domain_lo {
            return Err(format!("{name}: the lower bound {lo} is below {domain_lo}"));
        }
        if let Some(v) = l.fixed {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(format!(
                    "{name}: the fixed value {v} is outside [{lo}, {hi}]"
                ));
            }
        }
        Ok((lo, hi))
    }
}

/// Writes the flat parameters `p` into a copy of `template`, in the order of
/// [`ModelParams::param_names`] (`rho_d, rho_s, m, [rho_s2, m2], [rho_s3, m3],
/// [n | n, k], [rms_height_nm]`), without allocating and without validating (the caller builds a
/// [`specula_brdf::Model`], which validates). Missing values leave the template's.
pub fn apply_params(template: &ModelParams, p: &[f64]) -> ModelParams {
    let mut out = *template;
    let mut it = p.iter().copied();
    let mut set = |v: &mut f64| {
        if let Some(x) = it.next() {
            *v = x;
        }
    };
    set(&mut out.rho_d);
    set(&mut out.lobe.rho_s);
    set(&mut out.lobe.m);
    for l in [&mut out.lobe2, &mut out.lobe3].into_iter().flatten() {
        set(&mut l.rho_s);
        set(&mut l.m);
    }
    match &mut out.index {
        Index::Real(n) => set(n),
        Index::Complex { n, k } => {
            set(n);
            set(k);
        }
        Index::AluminiumRakic | Index::AluminiumRakicLd => {}
    }
    if let Some(c) = &mut out.coherent {
        set(&mut c.rms_height_nm);
    }
    out
}

impl ModelSpec {
    /// The paper's model named `name` ([`crate::ModelChoice`]): a distribution
    /// (`beckmann`, `paper-exp`, `scatmech-exp`, `ggx`), `mix` ([`ModelSpec::paper_mix`]) or
    /// a pair `a+b` (`beckmann+ggx`: lobe 1 of distribution a, lobe 2 of b) or a triple
    /// `a+b+c` (lobes 1, 2, 3).
    pub fn named(name: &str) -> Option<ModelSpec> {
        name.parse::<crate::ModelChoice>()
            .ok()
            .map(crate::ModelChoice::spec)
    }

    /// Every single lobe and every pair `a+b` (a ≤ b in the order of [`Distribution::ALL`],
    /// both lobes of one distribution included): the models `compare` can rank. 4 + 10.
    pub fn singles_and_pairs() -> Vec<ModelSpec> {
        let all = Distribution::ALL;
        let mut out: Vec<ModelSpec> = all.iter().map(|&d| ModelSpec::paper(d)).collect();
        for (i, &a) in all.iter().enumerate() {
            for &b in &all[i..] {
                out.push(ModelSpec {
                    family: Family::Mix(a, b),
                    ..ModelSpec::paper(a)
                });
            }
        }
        out
    }

    /// Every triple `a+b+c` (a ≤ b ≤ c in the order of [`Distribution::ALL`], repeats
    /// included): 20 three-lobe models, which `compare` ranks only when asked.
    pub fn triples() -> Vec<ModelSpec> {
        let all = Distribution::ALL;
        let mut out = Vec::new();
        for (i, &a) in all.iter().enumerate() {
            for (j, &b) in all.iter().enumerate().skip(i) {
                for &c in &all[j..] {
                    out.push(ModelSpec {
                        family: Family::Triple(a, b, c),
                        ..ModelSpec::paper(a)
                    });
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn models_are_named_as_the_cli_and_the_explorer_name_them() {
        assert_eq!(ModelSpec::named("mix"), Some(ModelSpec::paper_mix()));
        assert_eq!(
            ModelSpec::named("paper-exp"),
            Some(ModelSpec::paper(Distribution::PaperExponential))
        );
        assert_eq!(
            ModelSpec::named("ggx"),
            Some(ModelSpec::paper(Distribution::Ggx))
        );
        assert_eq!(ModelSpec::named("nope"), None);
        // Any pair of the four distributions.
        assert_eq!(
            ModelSpec::named("beckmann+ggx").map(|s| s.family),
            Some(Family::Mix(Distribution::Beckmann, Distribution::Ggx))
        );
        assert_eq!(
            ModelSpec::named("ggx+paper-exp").map(|s| s.family_name()),
            Some("mix(ggx+paper-exp)".to_string())
        );
        assert_eq!(ModelSpec::named("beckmann+nope"), None);
        // Any triple, named as it was given.
        let t = ModelSpec::named("beckmann+ggx+paper-exp").unwrap();
        assert_eq!(
            t.family,
            Family::Triple(
                Distribution::Beckmann,
                Distribution::Ggx,
                Distribution::PaperExponential
            )
        );
        assert_eq!(t.family_name(), "mix(beckmann+ggx+paper-exp)");
        assert_eq!(
            t.template().param_names(),
            ["rho_d", "rho_s", "m", "rho_s2", "m2", "rho_s3", "m3", "n"]
        );
        assert_eq!(ModelSpec::named("ggx+ggx+ggx+ggx"), None);
        assert_eq!(ModelSpec::triples().len(), 20);
        assert_eq!(ModelSpec::singles_and_pairs().len(), 14);
        // Every name of every family is one ParamLimits knows.
        for spec in ModelSpec::singles_and_pairs()
            .into_iter()
            .chain(ModelSpec::triples())
        {
            for f in [FresnelSpec::RealN, FresnelSpec::ComplexNk] {
                for n in spec.with_fresnel(f).template().param_names() {
                    assert!(
                        PARAM_NAMES.contains(&n) && default_bounds(n).is_some(),
                        "{n}"
                    );
                }
            }
        }
    }

    #[test]
    fn every_parameter_name_has_its_own_limit() {
        for (i, name) in PARAM_NAMES.iter().enumerate() {
            let mut l = ParamLimits::default();
            l.get_mut(name).unwrap().fixed = Some(i as f64);
            for other in PARAM_NAMES {
                let want = (other == *name).then_some(i as f64);
                assert_eq!(l.get(other).fixed, want, "{name} / {other}");
            }
        }
        assert!(ParamLimits::default().get_mut("m4").is_none());
    }

    #[test]
    fn apply_matches_with_params() {
        for spec in [
            ModelSpec::paper(Distribution::Ggx),
            ModelSpec::paper_mix().with_fresnel(FresnelSpec::ComplexNk),
            ModelSpec::named("ggx+beckmann+scatmech-exp")
                .unwrap()
                .with_fresnel(FresnelSpec::ComplexNk),
            ModelSpec::paper(Distribution::Beckmann).with_fresnel(FresnelSpec::AluminiumRakic),
        ] {
            let t = spec.template();
            let p: Vec<f64> = (0..t.param_names().len()).map(|i| 0.1 + i as f64).collect();
            assert_eq!(apply_params(&t, &p), t.with_params(&p).unwrap());
            assert_eq!(apply_params(&t, &t.params()), t);
        }
    }

    #[test]
    fn names_round_trip() {
        for d in Distribution::ALL {
            assert_eq!(
                ModelSpec::named(distribution_short_name(d)),
                Some(ModelSpec::paper(d))
            );
        }
        assert_eq!(ModelSpec::paper_mix().name(), "mix(beckmann+paper-exp)");
        assert_eq!(
            ModelSpec::paper(Distribution::Ggx)
                .with_normalization(Normalization::Microfacet)
                .with_fresnel(FresnelSpec::ComplexNk)
                .name(),
            "ggx/standard/nk"
        );
    }
}
