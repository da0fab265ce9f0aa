//! Carlson's symmetric elliptic integrals `R_F` and `R_D` (B. C. Carlson, "Numerical
//! computation of real or complex elliptic integrals", Numer. Algorithms 10, 1995), by
//! duplication. They give every extremal's time and position integrals in closed form (notes
//! section 10) with no quadrature error, in ~10 duplications each whatever the modulus.
//!
//! Written here rather than taken from a crate: two 20-line functions, allocation-free, and the
//! accuracy argued below; the special-function crates in reach bring far more than these.

/// Duplication stops when every argument is within this relative distance of their mean: the
/// truncated series then errs by about `ERRTOL^6 / 4` (~6e-17 for `R_F`, Carlson 1995 eq 2.2).
const RF_ERRTOL: f64 = 0.0025;
const RD_ERRTOL: f64 = 0.0015;
/// Each duplication quarters the arguments' spread relative to their mean once they are of one
/// order, and takes the square root of their ratio before: 60 cover every ratio a double holds
/// (two zero arguments, where the integrals diverge, would otherwise never stop).
const MAX_DUPLICATIONS: usize = 60;

/// `R_F(x, y, z) = 1/2 integral_0^inf dt / sqrt((t+x)(t+y)(t+z))`, for `x, y, z >= 0` with at
/// most one of them zero.
pub fn carlson_rf(x: f64, y: f64, z: f64) -> f64 {
    let (mut x, mut y, mut z) = (x, y, z);
    let mut n = 0;
    loop {
        n += 1;
        let (sx, sy, sz) = (x.sqrt(), y.sqrt(), z.sqrt());
        let lambda = sx * (sy + sz) + sy * sz;
        x = 0.25 * (x + lambda);
        y = 0.25 * (y + lambda);
        z = 0.25 * (z + lambda);
        let mean = (x + y + z) / 3.0;
        let (dx, dy, dz) = ((mean - x) / mean, (mean - y) / mean, (mean - z) / mean);
        if dx.abs().max(dy.abs()).max(dz.abs()) <= RF_ERRTOL
            || !mean.is_finite()
            || n >= MAX_DUPLICATIONS
        {
            let e2 = dx * dy - dz * dz;
            let e3 = dx * dy * dz;
            return (1.0 + (e2 / 24.0 - 0.1 - 3.0 / 44.0 * e3) * e2 + e3 / 14.0) / mean.sqrt();
        }
    }
}

/// `R_D(x, y, z) = 3/2 integral_0^inf dt / ((t+z) sqrt((t+x)(t+y)(t+z)))`, for `x, y >= 0` (at
/// most one zero) and `z > 0`.
pub fn carlson_rd(x: f64, y: f64, z: f64) -> f64 {
    carlson_rf_rd(x, y, z).1
}

/// `(R_F(x, y, z), R_D(x, y, z))` from one duplication sequence: both use the same `lambda`
/// steps, so the pair costs one `R_D`. Stops when both truncations are within their tolerance.
pub fn carlson_rf_rd(x: f64, y: f64, z: f64) -> (f64, f64) {
    const C1: f64 = 3.0 / 14.0;
    const C2: f64 = 1.0 / 6.0;
    const C3: f64 = 9.0 / 22.0;
    const C4: f64 = 3.0 / 26.0;
    const C5: f64 = 0.25 * C3;
    const C6: f64 = 1.5 * C4;
    let (mut x, mut y, mut z) = (x, y, z);
    let (mut sum, mut fac) = (0.0, 1.0);
    let mut n = 0;
    loop {
        n += 1;
        let (sx, sy, sz) = (x.sqrt(), y.sqrt(), z.sqrt());
        let lambda = sx * (sy + sz) + sy * sz;
        sum += fac / (sz * (z + lambda));
        fac *= 0.25;
        x = 0.25 * (x + lambda);
        y = 0.25 * (y + lambda);
        z = 0.25 * (z + lambda);
        let mf = (x + y + z) / 3.0;
        let md = 0.2 * (x + y + 3.0 * z);
        // The spreads against the means scaled, not divided: one division a duplication.
        let spread = |m: f64| (m - x).abs().max((m - y).abs()).max((m - z).abs());
        let done = (spread(mf) <= RF_ERRTOL * mf && spread(md) <= RD_ERRTOL * md)
            || !md.is_finite()
            || n >= MAX_DUPLICATIONS;
        if done {
            let (fx, fy, fz) = ((mf - x) / mf, (mf - y) / mf, (mf - z) / mf);
            let (dx, dy, dz) = ((md - x) / md, (md - y) / md, (md - z) / md);
            let e2 = fx * fy - fz * fz;
            let e3 = fx * fy * fz;
            let rf = (1.0 + (e2 / 24.0 - 0.1 - 3.0 / 44.0 * e3) * e2 + e3 / 14.0) / mf.sqrt();
            let ea = dx * dy;
            let eb = dz * dz;
            let ec = ea - eb;
            let ed = ea - 6.0 * eb;
            let ee = ed + ec + ec;
            let rd = 3.0 * sum
                + fac
                    * (1.0
                        + ed * (-C1 + C5 * ed - C6 * dz * ee)
                        + dz * (C2 * ee + dz * (-C3 * ec + dz * C4 * ea)))
                    / (md * md.sqrt());
            return (rf, rd);
        }
    }
}

/// Incomplete Legendre integrals `F(phi, k)` and `E(phi, k)` for `phi` in `[0, pi/2]`, given as
/// `sin phi`, `cos^2 phi` and `Delta^2 = 1 - k^2 sin^2 phi` (the callers know these without
/// cancellation), and `k^2`.
pub fn legendre_fe(sin_phi: f64, cos2_phi: f64, delta2: f64, k2: f64) -> (f64, f64) {
    if sin_phi == 0.0 {
        return (0.0, 0.0);
    }
    let (rf, rd) = carlson_rf_rd(cos2_phi, delta2, 1.0);
    let s3 = sin_phi * sin_phi * sin_phi;
    (sin_phi * rf, sin_phi * rf - k2 / 3.0 * s3 * rd)
}

/// Bulirsch's iteration for the complete integrals stops when its modulus sequence agrees to
/// this: it converges quadratically, so the result then errs by about its square (~1e-16).
const CEL_TOL: f64 = 1.5e-8;

/// The complete integrals `(K(k), E(k))` from the complementary modulus `k' = sqrt(1 - k^2) in
/// (0, 1]`, by Bulirsch's `cel(k', 1, 1, b)` with `b = 1` and `b = k'^2` (R. Bulirsch, "Numerical
/// calculation of elliptic integrals and elliptic functions III", Numer. Math. 13, 1969; as
/// `cel` in Numerical Recipes, 2nd ed., section 6.11). Both share one sequence of moduli: a
/// square root an iteration, about six iterations for `k' = 1e-9`, against `carlson_rf_rd`'s
/// ten duplications of three square roots. Every term stays positive (`p = 1`): no
/// cancellation, where `E` from the arithmetic-geometric mean's sum loses digits as `k' -> 0`.
pub fn complete_ke(kc: f64) -> (f64, f64) {
    let (mut qc, mut e, mut em, mut p) = (kc, kc, 1.0, 1.0);
    // (a, b) of K and of E.
    let (mut ak, mut bk, mut ae, mut be) = (1.0, 1.0, 1.0, kc * kc);
    for _ in 0..MAX_DUPLICATIONS {
        let inv_p = 1.0 / p;
        let g = e * inv_p;
        let (fk, fe) = (ak, ae);
        ak += bk * inv_p;
        ae += be * inv_p;
        bk = 2.0 * (bk + fk * g);
        be = 2.0 * (be + fe * g);
        p += g;
        let last = em;
        em += qc;
        if (last - qc).abs() <= last * CEL_TOL {
            break;
        }
        qc = 2.0 * e.sqrt();
        e = qc * em;
    }
    let to = |a: f64, b: f64| std::f64::consts::FRAC_PI_2 * (b + a * em) / (em * (em + p));
    (to(ak, bk), to(ae, be))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    /// Gauss-Legendre on many panels of a smooth integrand: an independent evaluation.
    fn quad(f: impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
        let (x, w) = (
            [
                -0.906_179_845_938_664,
                -0.538_469_310_105_683,
                0.0,
                0.538_469_310_105_683,
                0.906_179_845_938_664,
            ],
            [
                0.236_926_885_056_189,
                0.478_628_670_499_366,
                0.568_888_888_888_889,
                0.478_628_670_499_366,
                0.236_926_885_056_189,
            ],
        );
        let n = 400;
        let h = (b - a) / n as f64;
        (0..n)
            .map(|i| {
                let m = a + (i as f64 + 0.5) * h;
                (0..5).map(|j| w[j] * f(m + 0.5 * h * x[j])).sum::<f64>() * 0.5 * h
            })
            .sum()
    }

    #[test]
    fn known_values() {
        // R_F(0, 1, 2) = Gamma(1/4)^2 / (4 sqrt(2 pi)) (Carlson 1995, section 3).
        assert!((carlson_rf(0.0, 1.0, 2.0) - 1.311_028_777_146_059_9).abs() < 1e-15);
        // R_D(0, 2, 1) = 3 sqrt(pi) Gamma(3/4) / Gamma(1/4) (Carlson 1995, section 3).
        assert!((carlson_rd(0.0, 2.0, 1.0) - 1.797_210_352_103_388_3).abs() < 1e-15);
        // R_F(x, x, x) = x^(-1/2), R_D(x, x, x) = x^(-3/2).
        assert!((carlson_rf(4.0, 4.0, 4.0) - 0.5).abs() < 1e-16);
        assert!((carlson_rd(4.0, 4.0, 4.0) - 0.125).abs() < 1e-16);
    }

    #[test]
    fn the_pair_matches_the_single_integrals() {
        for &(x, y, z) in &[
            (0.0, 0.3, 1.0),
            (0.2, 1e-12, 1.0),
            (1.0, 2.0, 3.0),
            (0.0, 1e-30, 1.0),
        ] {
            let (f, d) = carlson_rf_rd(x, y, z);
            assert!((f - carlson_rf(x, y, z)).abs() <= 1e-15 * f, "{x} {y} {z}");
            assert!((d - carlson_rd(x, y, z)).abs() <= 1e-15 * d, "{x} {y} {z}");
        }
    }

    /// Bulirsch's complete integrals against values to 20 digits (mpmath's `ellipk`, `ellipe`
    /// at `m = 1 - k'^2`, 30 digits working precision), down to the small-`a` forms' threshold
    /// `k' = 1e-9` (`family::ASYMPTOTIC_SIN_HALF`); and against Carlson's (an independent
    /// algorithm) on a fine sweep of `k'`: `K` to rounding, `E` to Carlson's own error, whose
    /// `R_F - k^2 R_D / 3` cancels by `K / E` (at most 22 here; measured against mpmath at 301
    /// points: Carlson's `E` errs by up to 1.4e-14, this one's by 6.6e-16).
    #[test]
    #[allow(clippy::excessive_precision)] // mpmath's 20 digits, as printed
    fn complete_integrals_match_reference_values_and_carlson() {
        let reference = [
            (0.5, 2.1565156474996432354, 1.2110560275684595248),
            (1e-1, 3.6956373629898746229, 1.0159935450252239371),
            (1e-3, 8.2940514636154399645, 1.0000038970261720612),
            (1e-5, 12.899219826387599453, 1.0000000006199609913),
            (1e-7, 17.504390012078251713, 1.000000000000085022),
            (1e-9, 22.109560198066293656, 1.0000000000000000108),
        ];
        for (kc, k_ref, e_ref) in reference {
            let (k, e) = complete_ke(kc);
            assert!(((k - k_ref) / k_ref).abs() < 1e-15, "K({kc}) = {k}");
            assert!(((e - e_ref) / e_ref).abs() < 1e-15, "E({kc}) = {e}");
        }
        for i in 0..=900 {
            let kc = 10f64.powf(-(i as f64) / 100.0);
            let (k, e) = complete_ke(kc);
            let (fk, fe) = legendre_fe(1.0, 0.0, kc * kc, (1.0 - kc) * (1.0 + kc));
            assert!(((k - fk) / fk).abs() < 1e-15, "K at k' = {kc}: {k} vs {fk}");
            let cancel = fk / fe;
            assert!(
                ((e - fe) / fe).abs() < 1e-15 * cancel,
                "E at k' = {kc}: {e} vs {fe}"
            );
        }
        let (k, e) = complete_ke(1.0);
        assert!((k - PI / 2.0).abs() < 1e-16 && (e - PI / 2.0).abs() < 1e-16);
    }

    #[test]
    fn legendre_forms_match_quadrature() {
        for &k2 in &[0.0, 0.3, 0.9, 0.999] {
            for &phi in &[0.1, 0.7, 1.3, FRAC_PI_2] {
                let (s, c) = f64::sin_cos(phi);
                let (f, e) = legendre_fe(s, c * c, 1.0 - k2 * s * s, k2);
                let fq = quad(|t| 1.0 / (1.0 - k2 * t.sin().powi(2)).sqrt(), 0.0, phi);
                let eq = quad(|t| (1.0 - k2 * t.sin().powi(2)).sqrt(), 0.0, phi);
                assert!((f - fq).abs() < 1e-13, "F k2={k2} phi={phi}: {f} vs {fq}");
                assert!((e - eq).abs() < 1e-13, "E k2={k2} phi={phi}: {e} vs {eq}");
            }
        }
        // E(pi/2, 0) = F(pi/2, 0) = pi/2.
        let (f, e) = legendre_fe(1.0, 0.0, 1.0, 0.0);
        assert!((f - PI / 2.0).abs() < 1e-15 && (e - PI / 2.0).abs() < 1e-15);
    }
}
