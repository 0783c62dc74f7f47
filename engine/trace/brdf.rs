//! The glTF 2.0 metallic-roughness BSDF (glTF spec Appendix B) with `KHR_materials_specular`,
//! `KHR_materials_ior` and thin-walled `KHR_materials_transmission`, for the path tracer.
//!
//! # Convention
//! Every direction is a unit vector in the local shading frame (z = shading normal, see
//! [`crate::math::Frame`]); `wo` points towards the viewer, `wi` towards the light. The BSDF is
//! **two-sided**: a `wo` below the surface (`wo.z < 0`) is handled as the mirror image (both
//! directions' z negated), so "above" always means "on `wo`'s side" and an opaque material
//! scatters nothing to the other side. A `wo` exactly in the tangent plane scatters nothing.
//! [`Bsdf::eval`] returns `f(wo, wi)·|cos θi|`.
//!
//! # Lobes
//! With `α = max(roughness², ALPHA_MIN)`, `h = normalize(wo + wi)`:
//! - GGX / Trowbridge–Reitz `D(h) = α² / (π ((n·h)²(α² − 1) + 1)²)`, evaluated as
//!   `α² / (π (sin²θh + α² cos²θh)²)` (no cancellation at small α).
//! - Height-correlated Smith visibility (the spec's `V = G / (4 |n·l| |n·v|)`):
//!   `V = 0.5 / (n·l √((n·v)²(1 − α²) + α²) + n·v √((n·l)²(1 − α²) + α²))`.
//! - Schlick Fresnel `F(c) = F0 + (F90 − F0)(1 − c)⁵` with `c = v·h`.
//!   Dielectric (`KHR_materials_specular`, `KHR_materials_ior`):
//!   `F0 = min(((ior − 1)/(ior + 1))² · specular_color, 1) · specular`, `F90 = specular`.
//!   Metal: `F0 = base_color`, `F90 = 1`.
//! - Specular reflection `f_s = ((1 − metallic) F_dielectric + metallic F_metal) · D · V`
//!   (exactly the spec's `mix(dielectric_brdf, metal_brdf, metallic)` for the specular layer).
//! - Base layer of the dielectric, `mix(diffuse, thin-walled btdf, transmission)` as in
//!   `KHR_materials_transmission`: Lambert `base_color / π` and, for `wi` on the other side,
//!   the specular lobe mirrored through the tangent plane (`wi' = (wi.x, wi.y, −wi.z)`),
//!   tinted by `base_color`: `f_t = base_color · D(h') · V(wo, wi')`, `h' = normalize(wo + wi')`.
//!
//! # Why the base layer is weighted by albedo scaling, not by `1 − F(v·h)`
//! The spec's `fresnel_mix` weights the base layer by `1 − max(F(v·h))`. That is not energy
//! conserving: at grazing `wo` a smooth white dielectric reflects `F(cos θo) ≈ 1` specularly
//! *and* keeps ≈ 0.96 of its diffuse albedo (measured white-furnace albedo of a smooth white
//! dielectric: 1.07 at cos θo = 0.4, 1.41 at 0.15, 1.79 at 0.03). DESIGN §1 wants a
//! physically based path tracer, so the base layer is instead weighted by the specular layer's
//! directional albedo (albedo scaling, Kulla & Conty 2017 "Revisiting Physically Based Shading
//! at Imageworks"; the same device the glTF sheen/clearcoat extensions use):
//! `E(μ) = F0max · A(μ, α) + (F90 − F0max) · B(μ, α)` with `A = ∫ D V cos θi dωi` and
//! `B = ∫ (1 − v·h)⁵ D V cos θi dωi` (Schlick is linear in F0, F90, so this is exact), tabulated
//! once (`SpecularAlbedoTable`); `Ē = ∫ E(μ) 2μ dμ`. Then
//! - diffuse: `f_d = (1 − metallic)(1 − transmission) · base/π · (1 − E(μo))(1 − E(μi)) / (1 − Ē)`:
//!   reciprocal, and its directional albedo is exactly `(1 − E(μo)) · base` (the integral of the
//!   piecewise-linear table is taken exactly), so a white dielectric has albedo
//!   `E_true(μo) + 1 − E_table(μo) ≈ 1`;
//! - transmission: `f_t · (1 − metallic) · transmission · min(1 − E(μo), 1 − E(μi'))`: reciprocal,
//!   and its albedo is at most `(1 − E(μo))` because the GGX lobe's own albedo is ≤ 1.
//!
//! With `specular = 0` (F0 = F90 = 0) the weight is 1 and the diffuse lobe is exactly Lambert.
//!
//! # Sampling
//! One lobe per sample, chosen with `u[0]` by probabilities proportional to each lobe's
//! directional albedo at `wo` (specular: `E`; diffuse and transmission: `(1 − E)·mean(base)`),
//! with a floor of [`LOBE_PROBABILITY_MIN`] for every lobe that can be non-zero, so the mixture
//! covers the BSDF's support. Specular reflection and transmission use GGX visible-normal sampling
//! (Heitz 2018, "Sampling the GGX Distribution of Visible Normals", JCGT 7(4)), whose pdf of
//! `wi = reflect(wo, h)` is `G1(wo) D(h) / (4 cos θo)`; the transmission lobe mirrors that
//! direction (mirroring preserves solid angle). The diffuse lobe is cosine-weighted.
//! [`Bsdf::pdf`] is the exact mixture pdf; a reflected direction that ends up below the surface
//! is rejected (`None`), so `pdf` integrates to the probability that `sample` succeeds.
#![forbid(unsafe_code)]

use std::f32::consts::{FRAC_1_PI, PI};
use std::sync::OnceLock;

use glam::Vec3;

/// The smallest GGX α (= roughness²): α = 2·10⁻³ keeps the peak of `D` (1/(πα²) ≈ 8·10⁴) and
/// every derived weight well inside f32, and leaves no delta lobe.
pub const ALPHA_MIN: f32 = 2e-3;

/// The smallest probability of choosing a lobe that can be non-zero (see the module docs).
pub const LOBE_PROBABILITY_MIN: f32 = 0.01;

/// Divisions guarded by this: below it a quantity counts as zero.
const TINY: f32 = 1e-12;

/// Material inputs as glTF gives them (after texturing). Out-of-range values are clamped by
/// [`Bsdf::new`]; non-finite values take the glTF default.
#[derive(Clone, Copy, Debug)]
pub struct BsdfParams {
    /// Linear RGB base colour, each channel in [0, 1]. glTF default 1.
    pub base_color: Vec3,
    /// In [0, 1]. glTF default 1.
    pub metallic: f32,
    /// Perceptual roughness in [0, 1]; α = roughness². glTF default 1.
    pub roughness: f32,
    /// Index of refraction, ≥ 1 (`KHR_materials_ior`). Default 1.5.
    pub ior: f32,
    /// `KHR_materials_specular` `specularFactor` in [0, 1]. Default 1.
    pub specular: f32,
    /// `KHR_materials_specular` `specularColorFactor`, linear RGB ≥ 0. Default 1.
    pub specular_color: Vec3,
    /// `KHR_materials_transmission` factor in [0, 1] (thin-walled). Default 0.
    pub transmission: f32,
}

impl Default for BsdfParams {
    /// The glTF defaults (a white rough metal, as the core spec's defaults are).
    fn default() -> Self {
        Self {
            base_color: Vec3::ONE,
            metallic: 1.0,
            roughness: 1.0,
            ior: 1.5,
            specular: 1.0,
            specular_color: Vec3::ONE,
            transmission: 0.0,
        }
    }
}

/// A sampled direction.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    /// The sampled `wi` (unit, local frame).
    pub wi: Vec3,
    /// `f(wo, wi)·|cos θi| / pdf`, finite and ≥ 0.
    pub weight: Vec3,
    /// The solid-angle pdf of the mixture, > 0.
    pub pdf: f32,
}

/// The BSDF at one shading point, ready to evaluate and sample.
#[derive(Clone, Copy, Debug)]
pub struct Bsdf {
    base_color: Vec3,
    metallic: f32,
    transmission: f32,
    specular: f32,
    alpha: f32,
    /// Dielectric F0 (RGB) and F90.
    f0: Vec3,
    f90: f32,
    /// A(μ), B(μ) at this α, on the table's μ nodes.
    albedo: SpecularAlbedo,
}

/// Lobe selection probabilities at one `wo`.
#[derive(Clone, Copy, Debug)]
struct LobeProbabilities {
    specular: f32,
    diffuse: f32,
    transmission: f32,
}

impl Bsdf {
    /// Sanitises `params` (clamps to the documented ranges, `α ≥ ALPHA_MIN`) and fetches the
    /// specular albedo table column for its α.
    pub fn new(params: &BsdfParams) -> Bsdf {
        let d = BsdfParams::default();
        let unit = |x: f32, default: f32| finite_or(x, default).clamp(0.0, 1.0);
        let base_color = params.base_color.to_array().map(|c| unit(c, 1.0));
        let specular_color = params
            .specular_color
            .to_array()
            .map(|c| finite_or(c, 1.0).max(0.0));
        let ior = finite_or(params.ior, d.ior).max(1.0);
        let specular = unit(params.specular, d.specular);
        let roughness = unit(params.roughness, d.roughness);
        let alpha = (roughness * roughness).max(ALPHA_MIN);
        let f0 = (Vec3::from(specular_color) * dielectric_f0(ior)).min(Vec3::ONE) * specular;
        Bsdf {
            base_color: Vec3::from(base_color),
            metallic: unit(params.metallic, d.metallic),
            transmission: unit(params.transmission, d.transmission),
            specular,
            alpha,
            f0,
            f90: specular,
            albedo: SpecularAlbedoTable::get().column(alpha),
        }
    }

    /// `f(wo, wi)·|cos θi|` (RGB, finite, ≥ 0).
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        let Some((wo, wi)) = orient(wo, wi) else {
            return Vec3::ZERO;
        };
        if wi.z > 0.0 {
            self.reflection(wo, wi)
        } else if wi.z < 0.0 {
            self.transmission_lobe(wo, mirror(wi))
        } else {
            Vec3::ZERO
        }
    }

    /// The solid-angle pdf with which [`Bsdf::sample`] returns `wi` (finite, ≥ 0).
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        let Some((wo, wi)) = orient(wo, wi) else {
            return 0.0;
        };
        let p = self.lobe_probabilities(wo.z);
        if wi.z > 0.0 {
            p.specular * self.reflection_pdf(wo, wi) + p.diffuse * wi.z * FRAC_1_PI
        } else if wi.z < 0.0 {
            p.transmission * self.reflection_pdf(wo, mirror(wi))
        } else {
            0.0
        }
    }

    /// Samples `wi` for `wo` with `u ∈ [0, 1)³` (`u[0]` picks the lobe, `u[1..]` the
    /// direction). `None` when the chosen lobe yields no valid direction (a reflection below the
    /// surface), when `wo` lies in the tangent plane, or when the BSDF is zero everywhere. The
    /// weight of a returned sample is zero only where `eval` is (a lobe chosen through the
    /// probability floor whose tint is zero).
    pub fn sample(&self, wo: Vec3, u: [f32; 3]) -> Option<BsdfSample> {
        let flip = wo.z < 0.0;
        let wo_up = if flip { mirror(wo) } else { wo };
        if wo_up.z <= 0.0 {
            return None;
        }
        let p = self.lobe_probabilities(wo_up.z);
        let wi_up = if u[0] < p.specular {
            self.sample_reflection(wo_up, u[1], u[2])?
        } else if u[0] < p.specular + p.diffuse {
            sample_cosine(u[1], u[2])?
        } else if p.transmission > 0.0 {
            mirror(self.sample_reflection(wo_up, u[1], u[2])?)
        } else {
            return None;
        };
        let wi = if flip { mirror(wi_up) } else { wi_up };
        let pdf = self.pdf(wo, wi);
        if !(pdf > 0.0 && pdf.is_finite()) {
            return None;
        }
        let weight = self.eval(wo, wi) / pdf;
        weight.is_finite().then_some(BsdfSample { wi, weight, pdf })
    }

    /// True when the BSDF is exactly Lambertian (`base_color/π · cos θi` on `wo`'s side, zero on
    /// the other), i.e. has no view-dependent part: `metallic == 0`, `specular == 0` (so
    /// F0 = F90 = 0 whatever the ior and specular colour) and `transmission == 0`, after
    /// clamping. Roughness does not matter then. A zero base colour with those is also "diffuse
    /// only" (black).
    pub fn is_diffuse_only(&self) -> bool {
        self.metallic == 0.0 && self.specular == 0.0 && self.transmission == 0.0
    }

    /// The directional albedo `∫ f |cos θi| dωi` averaged over cosine-weighted `wo` (RGB in
    /// [0, 1]), from the albedo table: exact for the specular and diffuse lobes up to the
    /// table's accuracy (≈ 10⁻³), an upper bound for the transmission lobe (its own GGX energy
    /// loss is ignored). Meant for Russian roulette and the planner, not for shading.
    pub fn albedo_estimate(&self) -> Vec3 {
        let (a, b) = (self.albedo.a_mean, self.albedo.b_mean);
        let dielectric_specular = self.f0 * a + (Vec3::splat(self.f90) - self.f0) * b;
        let metal_specular = self.base_color * a + (Vec3::ONE - self.base_color) * b;
        let base_layer = self.base_color * (1.0 - self.dielectric_albedo_mean());
        let m = self.metallic;
        ((1.0 - m) * (dielectric_specular + base_layer) + m * metal_specular)
            .clamp(Vec3::ZERO, Vec3::ONE)
    }

    /// `f·cos θi` for `wi` on `wo`'s side (both `z > 0`).
    fn reflection(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        let Some(h) = half_vector(wo, wi) else {
            return Vec3::ZERO;
        };
        let c = wo.dot(h).clamp(0.0, 1.0);
        let dv = ggx_d(h, self.alpha) * smith_v(wo.z, wi.z, self.alpha);
        let m = self.metallic;
        let fresnel =
            (1.0 - m) * schlick(self.f0, self.f90, c) + m * schlick(self.base_color, 1.0, c);
        let diffuse = self.base_color
            * ((1.0 - m) * (1.0 - self.transmission) * self.diffuse_weight(wo.z, wi.z) * FRAC_1_PI);
        (fresnel * dv + diffuse) * wi.z
    }

    /// `f·|cos θi|` of the thin-walled transmission for the mirrored `wi_m = (wi.x, wi.y, −wi.z)`.
    fn transmission_lobe(&self, wo: Vec3, wi_m: Vec3) -> Vec3 {
        let scale = (1.0 - self.metallic) * self.transmission;
        if scale <= 0.0 {
            return Vec3::ZERO;
        }
        let Some(h) = half_vector(wo, wi_m) else {
            return Vec3::ZERO;
        };
        let dv = ggx_d(h, self.alpha) * smith_v(wo.z, wi_m.z, self.alpha);
        let weight = (1.0 - self.dielectric_albedo(wo.z)).min(1.0 - self.dielectric_albedo(wi_m.z));
        self.base_color * (scale * weight * dv * wi_m.z)
    }

    /// `(1 − E(μo))(1 − E(μi)) / (1 − Ē)`: the albedo-scaling weight of the diffuse lobe.
    fn diffuse_weight(&self, mu_o: f32, mu_i: f32) -> f32 {
        let denominator = 1.0 - self.dielectric_albedo_mean();
        if denominator <= 1e-6 {
            return 0.0;
        }
        (1.0 - self.dielectric_albedo(mu_o)) * (1.0 - self.dielectric_albedo(mu_i)) / denominator
    }

    /// `E(μ) = F0max·A(μ) + (F90 − F0max)·B(μ)`, the dielectric specular layer's albedo.
    fn dielectric_albedo(&self, mu: f32) -> f32 {
        let (a, b) = self.albedo.at(mu);
        let f0 = self.f0.max_element();
        (f0 * a + (self.f90 - f0) * b).clamp(0.0, 1.0)
    }

    /// `Ē = ∫ E(μ) 2μ dμ`, exact for the piecewise-linear table.
    fn dielectric_albedo_mean(&self) -> f32 {
        let f0 = self.f0.max_element();
        (f0 * self.albedo.a_mean + (self.f90 - f0) * self.albedo.b_mean).clamp(0.0, 1.0)
    }

    /// Lobe probabilities from each lobe's albedo at `μo = cos θo > 0` (module docs).
    fn lobe_probabilities(&self, mu_o: f32) -> LobeProbabilities {
        let m = self.metallic;
        let (a, b) = self.albedo.at(mu_o);
        let metal = self.base_color * a + (Vec3::ONE - self.base_color) * b;
        let e = self.dielectric_albedo(mu_o);
        let base = (1.0 - m) * (1.0 - e) * mean(self.base_color);
        let tinted = m < 1.0 && self.base_color.max_element() > 0.0;
        let weights = [
            ((1.0 - m) * e + m * mean(metal), m > 0.0 || self.f90 > 0.0),
            (
                base * (1.0 - self.transmission),
                tinted && self.transmission < 1.0,
            ),
            (base * self.transmission, tinted && self.transmission > 0.0),
        ];
        let [s, d, t] = lobe_floor(weights);
        LobeProbabilities {
            specular: s,
            diffuse: d,
            transmission: t,
        }
    }

    /// Pdf of `wi = reflect(wo, h)` under visible-normal sampling: `G1(wo) D(h) / (4 cos θo)`.
    fn reflection_pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        match half_vector(wo, wi) {
            Some(h) => ggx_d(h, self.alpha) * g1_over_cos(wo.z, self.alpha) * 0.25,
            None => 0.0,
        }
    }

    /// A reflection direction from a visible normal; `None` if it points below the surface.
    fn sample_reflection(&self, wo: Vec3, u1: f32, u2: f32) -> Option<Vec3> {
        let h = sample_visible_normal(wo, self.alpha, u1, u2);
        let wi = (2.0 * wo.dot(h) * h - wo).normalize_or_zero();
        (wi.z > 0.0).then_some(wi)
    }
}

/// The Lambertian BSDF `base_color/π` that [`Bsdf`] reduces to when
/// [`Bsdf::is_diffuse_only`] holds, without the specular albedo table: what the integrator
/// evaluates in a scene whose every surface is Lambertian (the plan's effects say so). It
/// computes the same floating-point operations as [`Bsdf`] does for such a material (the
/// specular terms it leaves out are exact zeros there), so both give the same bits.
#[derive(Clone, Copy, Debug)]
pub struct Lambert {
    base_color: Vec3,
}

impl Lambert {
    /// The Lambertian lobe of `params`, whose base colour is sanitised as [`Bsdf::new`] does;
    /// every other field is ignored (the caller knows they are zero).
    pub fn new(params: &BsdfParams) -> Lambert {
        let base = params
            .base_color
            .to_array()
            .map(|c| finite_or(c, 1.0).clamp(0.0, 1.0));
        Lambert {
            base_color: Vec3::from(base),
        }
    }

    /// `f(wo, wi)·|cos θi|`: `base/π·|cos θi|` with `wi` on `wo`'s side, else 0.
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        match orient(wo, wi) {
            Some((_, wi)) if wi.z > 0.0 => self.base_color * FRAC_1_PI * wi.z,
            _ => Vec3::ZERO,
        }
    }

    /// The cosine-weighted pdf of `wi` on `wo`'s side.
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        match orient(wo, wi) {
            Some((_, wi)) if wi.z > 0.0 => wi.z * FRAC_1_PI,
            _ => 0.0,
        }
    }

    /// A cosine-weighted `wi` on `wo`'s side from `u[1..]` (`u[0]`, [`Bsdf::sample`]'s lobe
    /// choice, is unused, so both read the same dimensions); `None` for a black surface, as
    /// [`Bsdf::sample`] has no lobe to choose there.
    pub fn sample(&self, wo: Vec3, u: [f32; 3]) -> Option<BsdfSample> {
        if wo.z == 0.0 || self.base_color.max_element() <= 0.0 {
            return None;
        }
        let up = sample_cosine(u[1], u[2])?;
        let wi = if wo.z < 0.0 { mirror(up) } else { up };
        let pdf = self.pdf(wo, wi);
        if !(pdf > 0.0 && pdf.is_finite()) {
            return None;
        }
        let weight = self.eval(wo, wi) / pdf;
        weight.is_finite().then_some(BsdfSample { wi, weight, pdf })
    }
}

/// Normalises lobe weights `(weight, can_be_non_zero)` to probabilities, each active lobe at
/// least [`LOBE_PROBABILITY_MIN`]; all zero when no lobe is active.
fn lobe_floor(weights: [(f32, bool); 3]) -> [f32; 3] {
    let active = weights.map(|(w, on)| if on { w.max(0.0) } else { 0.0 });
    let sum: f32 = active.iter().sum();
    let floored = std::array::from_fn::<f32, 3, _>(|i| {
        if weights[i].1 {
            (active[i] / sum.max(TINY)).max(LOBE_PROBABILITY_MIN)
        } else {
            0.0
        }
    });
    let total: f32 = floored.iter().sum();
    if total <= 0.0 {
        return [0.0; 3];
    }
    floored.map(|p| p / total)
}

/// `((ior − 1)/(ior + 1))²`: 0.04 for ior 1.5.
pub fn dielectric_f0(ior: f32) -> f32 {
    let r = (ior - 1.0) / (ior + 1.0);
    r * r
}

/// Schlick's Fresnel `F0 + (F90 − F0)(1 − c)⁵`.
pub fn schlick(f0: Vec3, f90: f32, cos: f32) -> Vec3 {
    let x = (1.0 - cos).clamp(0.0, 1.0);
    let x5 = x * x * x * x * x;
    f0 + (Vec3::splat(f90) - f0) * x5
}

/// GGX `D(h) = α² / (π (sin²θh + α² cos²θh)²)` for a unit `h` with `h.z > 0`.
pub fn ggx_d(h: Vec3, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    let t = h.x * h.x + h.y * h.y + a2 * h.z * h.z;
    a2 / (PI * (t * t).max(TINY * TINY))
}

/// Height-correlated Smith visibility `V = G2 / (4 cos θo cos θi)` (glTF spec B.3.2), for
/// `cos θo, cos θi ≥ 0`; finite (α > 0 keeps the denominator positive unless both are 0).
pub fn smith_v(cos_o: f32, cos_i: f32, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    let lambda_o = (cos_o * cos_o * (1.0 - a2) + a2).sqrt();
    let lambda_i = (cos_i * cos_i * (1.0 - a2) + a2).sqrt();
    let denominator = cos_i * lambda_o + cos_o * lambda_i;
    if denominator <= TINY {
        return 0.0;
    }
    0.5 / denominator
}

/// `G1(wo) / cos θo = 2 / (cos θo + √(α² + (1 − α²) cos²θo))` (Smith masking, GGX).
fn g1_over_cos(cos_o: f32, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    2.0 / (cos_o + (a2 + (1.0 - a2) * cos_o * cos_o).sqrt()).max(TINY)
}

/// A GGX visible normal for `wo` (`wo.z > 0`), Heitz 2018 listing 1 (isotropic α).
fn sample_visible_normal(wo: Vec3, alpha: f32, u1: f32, u2: f32) -> Vec3 {
    let vh = Vec3::new(alpha * wo.x, alpha * wo.y, wo.z).normalize();
    let len2 = vh.x * vh.x + vh.y * vh.y;
    let t1 = if len2 > TINY {
        Vec3::new(-vh.y, vh.x, 0.0) / len2.sqrt()
    } else {
        Vec3::X
    };
    let t2 = vh.cross(t1);
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let p1 = r * phi.cos();
    let s = 0.5 * (1.0 + vh.z);
    let p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * r * phi.sin();
    let nh = p1 * t1 + p2 * t2 + (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt() * vh;
    Vec3::new(alpha * nh.x, alpha * nh.y, nh.z.max(0.0)).normalize_or(Vec3::Z)
}

/// Cosine-weighted hemisphere direction (Malley's method on the polar disk).
fn sample_cosine(u1: f32, u2: f32) -> Option<Vec3> {
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let z = (1.0 - u1).max(0.0).sqrt();
    (z > 0.0).then(|| Vec3::new(r * phi.cos(), r * phi.sin(), z))
}

/// `normalize(a + b)`, `None` when degenerate.
fn half_vector(a: Vec3, b: Vec3) -> Option<Vec3> {
    let h = a + b;
    let len2 = h.length_squared();
    (len2 > TINY).then(|| h / len2.sqrt())
}

/// Reflection through the tangent plane.
fn mirror(v: Vec3) -> Vec3 {
    Vec3::new(v.x, v.y, -v.z)
}

/// Brings `wo` to the upper hemisphere (two-sided BSDF), `None` for `wo.z == 0`.
fn orient(wo: Vec3, wi: Vec3) -> Option<(Vec3, Vec3)> {
    if wo.z > 0.0 {
        Some((wo, wi))
    } else if wo.z < 0.0 {
        Some((mirror(wo), mirror(wi)))
    } else {
        None
    }
}

fn mean(v: Vec3) -> f32 {
    (v.x + v.y + v.z) / 3.0
}

fn finite_or(x: f32, default: f32) -> f32 {
    if x.is_finite() {
        x
    } else {
        default
    }
}

/// Table nodes per axis: μ = k/(N − 1), √α = j/(N − 1).
const TABLE_N: usize = 32;
/// Quadrature samples per axis for one table entry (a stratified midpoint grid).
const TABLE_QUADRATURE: usize = 24;

/// `A(μ, α) = ∫ D V cos θi dωi` and `B(μ, α) = ∫ (1 − v·h)⁵ D V cos θi dωi`, the specular lobe's
/// directional albedo split into its F0 and F90 − F0 parts, on a `TABLE_N²` grid in
/// (μ = cos θo, √α), by visible-normal quadrature (weight `G2/G1`). Built once per process,
/// deterministically.
#[derive(Debug)]
struct SpecularAlbedoTable {
    /// `a[j][k]`: √α node j, μ node k.
    a: Vec<[f32; TABLE_N]>,
    b: Vec<[f32; TABLE_N]>,
}

/// One α's column of the table, with its cosine-weighted means.
#[derive(Clone, Copy, Debug)]
struct SpecularAlbedo {
    a: [f32; TABLE_N],
    b: [f32; TABLE_N],
    /// `∫ A(μ) 2μ dμ`, `∫ B(μ) 2μ dμ` of the piecewise-linear columns.
    a_mean: f32,
    b_mean: f32,
}

impl SpecularAlbedoTable {
    /// The process-wide table (computed on first use, ≈ 0.6 M GGX samples).
    fn get() -> &'static SpecularAlbedoTable {
        static TABLE: OnceLock<SpecularAlbedoTable> = OnceLock::new();
        TABLE.get_or_init(Self::build)
    }

    fn build() -> SpecularAlbedoTable {
        let step = 1.0 / (TABLE_N - 1) as f32;
        let mut a = vec![[0.0; TABLE_N]; TABLE_N];
        let mut b = vec![[0.0; TABLE_N]; TABLE_N];
        for j in 0..TABLE_N {
            let root_alpha = j as f32 * step;
            let alpha = (root_alpha * root_alpha).max(ALPHA_MIN);
            for k in 0..TABLE_N {
                // μ = 0 itself scatters nothing; its node holds the limit from just above.
                let mu = (k as f32 * step).max(1e-3);
                (a[j][k], b[j][k]) = Self::integrate(mu, alpha);
            }
        }
        SpecularAlbedoTable { a, b }
    }

    /// `(A, B)` at one (μ, α) by a stratified visible-normal quadrature.
    fn integrate(mu: f32, alpha: f32) -> (f32, f32) {
        let wo = Vec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
        let (mut a, mut b) = (0.0f64, 0.0f64);
        let n = TABLE_QUADRATURE;
        for i in 0..n * n {
            let u1 = ((i / n) as f32 + 0.5) / n as f32;
            let u2 = ((i % n) as f32 + 0.5) / n as f32;
            let h = sample_visible_normal(wo, alpha, u1, u2);
            let c = wo.dot(h).clamp(0.0, 1.0);
            let wi = 2.0 * c * h - wo;
            if wi.z <= 0.0 {
                continue;
            }
            // f cos / pdf = D V cos θi / (G1 D / (4 cos θo)) = G2 / G1.
            let g2_over_g1 = 4.0 * smith_v(mu, wi.z, alpha) * wi.z / g1_over_cos(mu, alpha);
            a += g2_over_g1 as f64;
            b += (g2_over_g1 * (1.0 - c).powi(5)) as f64;
        }
        let count = (n * n) as f64;
        ((a / count) as f32, (b / count) as f32)
    }

    /// The column for `alpha`, linearly interpolated in √α.
    fn column(&self, alpha: f32) -> SpecularAlbedo {
        let (j, t) = node((alpha.max(0.0)).sqrt());
        let lerp = |rows: &[[f32; TABLE_N]]| {
            std::array::from_fn(|k| rows[j][k] * (1.0 - t) + rows[j + 1][k] * t)
        };
        let (a, b) = (lerp(&self.a), lerp(&self.b));
        SpecularAlbedo {
            a,
            b,
            a_mean: cosine_mean(&a),
            b_mean: cosine_mean(&b),
        }
    }
}

impl SpecularAlbedo {
    /// `(A(μ), B(μ))`, linear between the μ nodes.
    fn at(&self, mu: f32) -> (f32, f32) {
        let (k, t) = node(mu);
        let lerp = |v: &[f32; TABLE_N]| v[k] * (1.0 - t) + v[k + 1] * t;
        (lerp(&self.a), lerp(&self.b))
    }
}

/// The node index `k ≤ N − 2` and fraction `t ∈ [0, 1]` of `x ∈ [0, 1]` on the table axis.
fn node(x: f32) -> (usize, f32) {
    let scaled = finite_or(x, 0.0).clamp(0.0, 1.0) * (TABLE_N - 1) as f32;
    let k = (scaled.floor() as usize).min(TABLE_N - 2);
    (k, (scaled - k as f32).clamp(0.0, 1.0))
}

/// `∫₀¹ E(μ) 2μ dμ` of the piecewise-linear `E` on the nodes μ_k = k·h: segment `[a, a + h]`
/// contributes `E_k (a h + h²/3) + E_{k+1} (a h + 2h²/3)`.
fn cosine_mean(values: &[f32; TABLE_N]) -> f32 {
    let h = 1.0 / (TABLE_N - 1) as f64;
    let sum: f64 = (0..TABLE_N - 1)
        .map(|k| {
            let a = k as f64 * h;
            values[k] as f64 * (a * h + h * h / 3.0)
                + values[k + 1] as f64 * (a * h + 2.0 * h * h / 3.0)
        })
        .sum();
    sum as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dielectric(roughness: f32) -> Bsdf {
        Bsdf::new(&BsdfParams {
            base_color: Vec3::new(0.8, 0.5, 0.2),
            metallic: 0.0,
            roughness,
            ..BsdfParams::default()
        })
    }

    #[test]
    fn dielectric_f0_of_ior_1_5_is_0_04() {
        assert!((dielectric_f0(1.5) - 0.04).abs() < 1e-7);
        let b = dielectric(0.5);
        assert!((b.f0 - Vec3::splat(0.04)).abs().max_element() < 1e-7);
        assert_eq!(b.f90, 1.0);
        assert_eq!(dielectric_f0(1.0), 0.0);
    }

    #[test]
    fn specular_extension_scales_f0_and_f90() {
        let b = Bsdf::new(&BsdfParams {
            specular: 0.5,
            specular_color: Vec3::new(2.0, 1.0, 100.0),
            ..BsdfParams::default()
        });
        let expected = Vec3::new(0.08, 0.04, 1.0) * 0.5;
        assert!((b.f0 - expected).abs().max_element() < 1e-6, "{:?}", b.f0);
        assert_eq!(b.f90, 0.5);
    }

    #[test]
    fn schlick_hits_f0_and_f90() {
        let f0 = Vec3::new(0.9, 0.6, 0.3);
        assert_eq!(schlick(f0, 1.0, 1.0), f0);
        assert_eq!(schlick(f0, 1.0, 0.0), Vec3::ONE);
    }

    #[test]
    fn smooth_metal_reflects_its_base_colour_at_normal_incidence() {
        // For a smooth metal, ∫ f cos = F(1) · A(1, α) ≈ base colour (A ≈ 1).
        let base = Vec3::new(0.9, 0.6, 0.3);
        let b = Bsdf::new(&BsdfParams {
            base_color: base,
            roughness: 0.05,
            ..BsdfParams::default()
        });
        let (a, _) = b.albedo.at(1.0);
        assert!((a - 1.0).abs() < 2e-3, "A(1) = {a}");
        let albedo = b.eval(Vec3::Z, Vec3::Z) / b.pdf(Vec3::Z, Vec3::Z);
        assert!((albedo - base).abs().max_element() < 2e-3, "{albedo:?}");
    }

    #[test]
    fn lambert_is_base_over_pi() {
        let base = Vec3::new(0.7, 0.2, 0.0);
        let b = Bsdf::new(&BsdfParams {
            base_color: base,
            metallic: 0.0,
            specular: 0.0,
            ..BsdfParams::default()
        });
        assert!(b.is_diffuse_only());
        let wo = Vec3::new(0.6, 0.0, 0.8);
        let wi = Vec3::new(0.0, -0.28, 0.96);
        let f = b.eval(wo, wi) / wi.z;
        assert!((f - base * FRAC_1_PI).abs().max_element() < 1e-7, "{f:?}");
        assert_eq!(b.eval(wo, mirror(wi)), Vec3::ZERO, "opaque: nothing below");
        assert!(!dielectric(0.5).is_diffuse_only());
    }

    #[test]
    fn lambert_gives_the_diffuse_only_bsdfs_bits() {
        // Base colours inside and outside [0, 1] (clamped alike), any roughness and ior:
        // eval, pdf and sample agree bit for bit, on both sides and for grazing `wo`.
        let cases = [
            (Vec3::new(0.7, 0.2, 0.0), 1.0, 1.5),
            (Vec3::new(1.3, 0.5, -0.2), 0.1, 2.0),
        ];
        for (base, roughness, ior) in cases {
            let params = BsdfParams {
                base_color: base,
                metallic: 0.0,
                roughness,
                ior,
                specular: 0.0,
                ..BsdfParams::default()
            };
            let (full, lambert) = (Bsdf::new(&params), Lambert::new(&params));
            for k in 0..64u32 {
                let u = [(k as f32 + 0.5) / 64.0, ((k * 37) % 64) as f32 / 64.0, 0.37];
                let side = if k % 2 == 0 { 1.0 } else { -1.0 };
                let wo = Vec3::new(0.3, -0.2, side * (0.01 + u[0])).normalize();
                let wi = Vec3::new(u[1] - 0.5, 0.4, side * (u[0] - 0.3)).normalize();
                let bits = |v: Vec3| v.to_array().map(f32::to_bits);
                assert_eq!(
                    bits(full.eval(wo, wi)),
                    bits(lambert.eval(wo, wi)),
                    "{wo} {wi}"
                );
                assert_eq!(full.pdf(wo, wi).to_bits(), lambert.pdf(wo, wi).to_bits());
                let (a, b) = (full.sample(wo, u), lambert.sample(wo, u));
                assert_eq!(
                    a.map(|s| (bits(s.wi), bits(s.weight), s.pdf.to_bits())),
                    b.map(|s| (bits(s.wi), bits(s.weight), s.pdf.to_bits()))
                );
            }
        }
    }

    #[test]
    fn a_black_lambertian_scatters_nothing_and_never_samples() {
        let b = Bsdf::new(&BsdfParams {
            base_color: Vec3::ZERO,
            metallic: 0.0,
            specular: 0.0,
            ..BsdfParams::default()
        });
        assert!(b.sample(Vec3::Z, [0.3, 0.3, 0.3]).is_none());
        assert!(Lambert::new(&BsdfParams {
            base_color: Vec3::ZERO,
            ..BsdfParams::default()
        })
        .sample(Vec3::Z, [0.3, 0.3, 0.3])
        .is_none());
        assert_eq!(b.pdf(Vec3::Z, Vec3::Z), 0.0);
        assert_eq!(b.albedo_estimate(), Vec3::ZERO);
    }

    #[test]
    fn cosine_mean_of_one_is_one() {
        assert!((cosine_mean(&[1.0; TABLE_N]) - 1.0).abs() < 1e-6);
        let linear: [f32; TABLE_N] = std::array::from_fn(|k| k as f32 / (TABLE_N - 1) as f32);
        assert!(
            (cosine_mean(&linear) - 2.0 / 3.0).abs() < 1e-6,
            "∫ μ 2μ dμ = 2/3"
        );
    }

    #[test]
    fn ggx_d_integrates_projected_to_one() {
        // ∫ D(h) cos θh dωh = 1 (midpoint rule in θh, φ-symmetric).
        for alpha in [0.05f32, 0.3, 1.0] {
            let n = 20000;
            let dtheta = 0.5 * PI / n as f32;
            let integral: f64 = (0..n)
                .map(|i| {
                    let theta = (i as f32 + 0.5) * dtheta;
                    let h = Vec3::new(theta.sin(), 0.0, theta.cos());
                    (ggx_d(h, alpha) * h.z * theta.sin() * dtheta * 2.0 * PI) as f64
                })
                .sum();
            assert!((integral - 1.0).abs() < 1e-3, "α {alpha}: {integral}");
        }
    }
}
