//! Matrix exponential of a fixed-size matrix by scaling and squaring with the [13/13] Padé
//! approximant (N. J. Higham, "The scaling and squaring method for the matrix exponential
//! revisited", SIAM J. Matrix Anal. Appl. 26(4), 2005). Stack-only: it never allocates.

use nalgebra::{Const, DimMin, SMatrix};

/// Numerator coefficients of the [13/13] Padé approximant of exp.
const PADE13: [f64; 14] = [
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
];

/// Largest 1-norm for which the [13/13] approximant is accurate to double precision unscaled.
const THETA13: f64 = 5.371920351148152;

/// `exp(m)`, or None when `m` is not finite.
pub fn expm<const N: usize>(m: &SMatrix<f64, N, N>) -> Option<SMatrix<f64, N, N>>
where
    Const<N>: DimMin<Const<N>, Output = Const<N>>,
{
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let norm1 = m
        .column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let squarings = if norm1 > THETA13 {
        (norm1 / THETA13).log2().ceil() as i32
    } else {
        0
    };
    let a = m * 2f64.powi(-squarings);
    let b = &PADE13;
    let id = SMatrix::<f64, N, N>::identity();
    let a2 = a * a;
    let a4 = a2 * a2;
    let a6 = a4 * a2;
    let u = a
        * (a6 * (a6 * b[13] + a4 * b[11] + a2 * b[9])
            + a6 * b[7]
            + a4 * b[5]
            + a2 * b[3]
            + id * b[1]);
    let v =
        a6 * (a6 * b[12] + a4 * b[10] + a2 * b[8]) + a6 * b[6] + a4 * b[4] + a2 * b[2] + id * b[0];
    let mut r = (v - u).lu().solve(&(v + u))?;
    for _ in 0..squarings {
        r = r * r;
    }
    Some(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn rotation_generator_exponentiates_to_a_rotation() {
        for theta in [0.1, 1.0, 3.0, 25.0] {
            let k = Matrix3::new(0.0, -theta, 0.0, theta, 0.0, 0.0, 0.0, 0.0, 0.0);
            let r = expm(&k).unwrap();
            let (s, c) = theta.sin_cos();
            let want = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
            assert!((r - want).amax() < 1e-13 * theta.max(1.0), "theta {theta}");
        }
    }

    #[test]
    fn nilpotent_and_diagonal_cases_are_exact_series() {
        let n = Matrix3::new(0.0, 2.0, 3.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0);
        let want = Matrix3::identity() + n + n * n * 0.5;
        assert!((expm(&n).unwrap() - want).amax() < 1e-14);
        let d = Matrix3::from_diagonal(&nalgebra::Vector3::new(-30.0, 0.5, 12.0));
        let e = expm(&d).unwrap();
        for (i, x) in [-30.0f64, 0.5, 12.0].iter().enumerate() {
            assert!((e[(i, i)] / x.exp() - 1.0).abs() < 1e-13);
        }
        assert!(expm(&Matrix3::repeat(f64::NAN)).is_none());
    }
}
