//! Tyre force models: Dugoff (the paper's, eq. 3–5, here with combined slip) and the
//! Pacejka Magic Formula (a model the estimator was not derived from).
//!
//! Conventions: slip ratio κ = (Rω − u_w)/max(|Rω|, |u_w|) in [−1, 1], positive when
//! driving; slip angle α positive when the tyre's velocity points to the right of its
//! heading, giving a positive (leftward) lateral force: α = δ − atan(v_y/v_x) as in
//! eq. 7. (The paper's eq. 3 carries a minus sign that is inconsistent with its eq. 7;
//! here force and angle share one sign.)

use serde::{Deserialize, Serialize};

/// Which tyre model the simulator uses.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum TireModel {
    /// Dugoff's analytic model with combined slip.
    #[default]
    Dugoff,
    /// Pacejka's Magic Formula, combined through theoretical slip.
    MagicFormula,
}

impl std::str::FromStr for TireModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "dugoff" => Ok(TireModel::Dugoff),
            "magic-formula" => Ok(TireModel::MagicFormula),
            _ => Err(format!(
                "unknown tyre model `{s}`; expected dugoff or magic-formula"
            )),
        }
    }
}

impl std::fmt::Display for TireModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TireModel::Dugoff => "dugoff",
            TireModel::MagicFormula => "magic-formula",
        })
    }
}

/// Per-tyre constants.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct TireParams {
    /// Cornering stiffness, N/rad.
    pub cornering_stiffness: f64,
    /// Longitudinal stiffness, N per unit slip.
    pub longitudinal_stiffness: f64,
    /// Magic Formula C (lateral, longitudinal).
    pub mf_c: (f64, f64),
    /// Magic Formula E (lateral, longitudinal).
    pub mf_e: (f64, f64),
}

/// Longitudinal and lateral force in the wheel frame, N.
#[derive(Copy, Clone, Debug, PartialEq, Default)]
pub struct TireForce {
    /// Along the wheel heading.
    pub fx: f64,
    /// Perpendicular, to the left.
    pub fy: f64,
}

impl TireModel {
    /// Forces for slip ratio `kappa`, slip angle tangent `tan_alpha`, normal load `fz` (N)
    /// and road friction `mu`.
    #[inline]
    pub fn force(self, p: &TireParams, kappa: f64, tan_alpha: f64, fz: f64, mu: f64) -> TireForce {
        if fz <= 0.0 {
            return TireForce::default();
        }
        match self {
            TireModel::Dugoff => dugoff(p, kappa, tan_alpha, fz, mu),
            TireModel::MagicFormula => magic_formula(p, kappa, tan_alpha, fz, mu),
        }
    }
}

impl TireModel {
    /// Forces of four tyres at once (same meaning as [`TireModel::force`]).
    #[inline]
    pub fn forces(
        self,
        p: &[TireParams; 4],
        kappa: &[f64; 4],
        tan_alpha: &[f64; 4],
        fz: &[f64; 4],
        mu: &[f64; 4],
    ) -> [TireForce; 4] {
        match self {
            TireModel::Dugoff => dugoff4(p, kappa, tan_alpha, fz, mu),
            TireModel::MagicFormula => {
                std::array::from_fn(|i| self.force(&p[i], kappa[i], tan_alpha[i], fz[i], mu[i]))
            }
        }
    }
}

/// [`dugoff`] for four tyres: the same formula mapped over arrays, so the compiler
/// vectorises the divisions and square roots.
#[inline]
fn dugoff4(
    p: &[TireParams; 4],
    kappa: &[f64; 4],
    tan_a: &[f64; 4],
    fz: &[f64; 4],
    mu: &[f64; 4],
) -> [TireForce; 4] {
    std::array::from_fn(|i| dugoff(&p[i], kappa[i], tan_a[i], fz[i], mu[i]))
}

/// Dugoff: Fx = Cx·κ/(1−|κ|)·f(λ), Fy = Cy·tanα/(1−|κ|)·f(λ),
/// λ = μFz(1−|κ|) / (2·sqrt((Cx κ)² + (Cy tanα)²)), f = (2−λ)λ for λ < 1, else 1 (eq. 4–5).
/// Branch-free (selects only), so [`dugoff4`] vectorises.
#[inline(always)]
fn dugoff(p: &TireParams, kappa: f64, tan_a: f64, fz: f64, mu: f64) -> TireForce {
    let k = kappa.clamp(-1.0, 1.0);
    let sx = p.longitudinal_stiffness * k;
    let sy = p.cornering_stiffness * tan_a;
    // At zero slip sx = sy = 0, so the floor on s² only keeps the arithmetic finite.
    let half_inv_s = 0.5 / (sx * sx + sy * sy).max(1e-18).sqrt();
    let one_minus = 1.0 - k.abs();
    let grip = mu * fz.max(0.0);
    let lambda = grip * one_minus * half_inv_s;
    // f(λ)/(1−|κ|) written without dividing by (1−|κ|), which is 0 for a locked or
    // spinning wheel: for λ < 1 it equals μFz(2−λ)/(2s).
    let sliding = grip * (2.0 - lambda) * half_inv_s;
    let sticking = 1.0 / one_minus.max(1e-9);
    let gain = if lambda < 1.0 { sliding } else { sticking };
    TireForce {
        fx: sx * gain,
        fy: sy * gain,
    }
}

/// Magic Formula, y = D sin(C atan(Bx − E(Bx − atan Bx))), D = μFz, B = K/(C·D) so that
/// the slope at zero slip equals the same stiffness as Dugoff's. Combined slip by
/// theoretical slip: σ = sqrt(κ² + tan²α), each direction takes its share σ_i/σ of the
/// pure-slip force at σ (Pacejka, Tire and Vehicle Dynamics, sec. 4.3.2).
fn magic_formula(p: &TireParams, kappa: f64, tan_a: f64, fz: f64, mu: f64) -> TireForce {
    let sx = kappa.clamp(-1.0, 1.0);
    let sy = tan_a;
    let s = (sx * sx + sy * sy).sqrt();
    if s < 1e-12 {
        return TireForce::default();
    }
    let d = mu * fz;
    let curve = |stiffness: f64, c: f64, e: f64| {
        let b = stiffness / (c * d);
        let bx = b * s;
        d * (c * (bx - e * (bx - bx.atan())).atan()).sin()
    };
    let fx0 = curve(p.longitudinal_stiffness, p.mf_c.1, p.mf_e.1);
    let fy0 = curve(p.cornering_stiffness, p.mf_c.0, p.mf_e.0);
    TireForce {
        fx: sx / s * fx0,
        fy: sy / s * fy0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: TireParams = TireParams {
        cornering_stiffness: 30000.0,
        longitudinal_stiffness: 100000.0,
        mf_c: (1.3, 1.65),
        mf_e: (-0.2, 0.1),
    };

    #[test]
    fn linear_slope_is_the_stiffness() {
        for m in [TireModel::Dugoff, TireModel::MagicFormula] {
            let a = 1e-4;
            let f = m.force(&P, 0.0, f64::tan(a), 4000.0, 1.0);
            assert!(
                (f.fy / a - P.cornering_stiffness).abs() / P.cornering_stiffness < 1e-3,
                "{m}"
            );
            let f = m.force(&P, 1e-5, 0.0, 4000.0, 1.0);
            assert!(
                (f.fx / 1e-5 - P.longitudinal_stiffness).abs() / P.longitudinal_stiffness < 1e-3,
                "{m}"
            );
        }
    }

    #[test]
    fn friction_circle_bounds_force() {
        for m in [TireModel::Dugoff, TireModel::MagicFormula] {
            for &k in &[-1.0, -0.3, -0.05, 0.0, 0.02, 0.2, 1.0] {
                for &a in &[-0.5, -0.1, 0.0, 0.03, 0.2, 0.6] {
                    let f = m.force(&P, k, f64::tan(a), 4000.0, 0.4);
                    let mag = (f.fx * f.fx + f.fy * f.fy).sqrt();
                    assert!(mag <= 0.4 * 4000.0 * (1.0 + 1e-9), "{m} k={k} a={a}: {mag}");
                    assert!(f.fx.is_finite() && f.fy.is_finite());
                }
            }
        }
    }

    #[test]
    fn four_at_once_equals_one_by_one() {
        let ps = [P; 4];
        let k = [0.0, -0.3, 0.05, 1.0];
        let a = [0.1, 0.0, -0.02, 0.3];
        let fz = [4000.0, 0.0, 3000.0, 5000.0];
        let mu = [1.0, 0.5, 0.3, 0.9];
        for m in [TireModel::Dugoff, TireModel::MagicFormula] {
            let all = m.forces(&ps, &k, &a, &fz, &mu);
            for i in 0..4 {
                let one = m.force(&P, k[i], a[i], fz[i], mu[i]);
                assert!(
                    (all[i].fx - one.fx).abs() < 1e-9 && (all[i].fy - one.fy).abs() < 1e-9,
                    "{m} {i}"
                );
            }
        }
    }

    #[test]
    fn odd_symmetry_and_locked_wheel() {
        for m in [TireModel::Dugoff, TireModel::MagicFormula] {
            let a = m.force(&P, 0.1, 0.05, 4000.0, 0.8);
            let b = m.force(&P, -0.1, -0.05, 4000.0, 0.8);
            assert!((a.fx + b.fx).abs() < 1e-9 && (a.fy + b.fy).abs() < 1e-9);
        }
        // A locked wheel slides at the full friction force, no lateral stiffness left.
        let f = TireModel::Dugoff.force(&P, -1.0, 0.0, 4000.0, 0.5);
        assert!((f.fx + 2000.0).abs() < 1e-6, "{f:?}");
        assert_eq!(
            TireModel::Dugoff.force(&P, 0.1, 0.1, 0.0, 1.0),
            TireForce::default()
        );
    }
}
