//! NaN-aware comparison of simulated against reference vectors, for the fidelity tests and
//! `rl replay --report`. `f64::max` drops a NaN (`NaN.max(x) == x`), so a fold with it scores an
//! all-NaN vector as an error of 0; here a NaN or an infinity on either side, or vectors of
//! different lengths, is an error that says where it is.

use std::fmt;

/// Why two vectors could not be compared.
#[derive(Debug, Clone, PartialEq)]
pub enum CompareError {
    /// Element `index` of the simulated (`ours`) or reference vector is NaN or infinite.
    NonFinite { index: usize, ours: f64, reference: f64 },
    /// The vectors differ in length.
    Length { ours: usize, reference: usize },
}

impl fmt::Display for CompareError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CompareError::NonFinite { index, ours, reference } => {
                write!(f, "element {index} is not finite (ours {ours}, reference {reference})")
            }
            CompareError::Length { ours, reference } => {
                write!(f, "{ours} elements against the reference's {reference}")
            }
        }
    }
}

impl std::error::Error for CompareError {}

/// max_i |ours_i - reference_i|, or the first element where either is not finite.
pub fn max_abs_diff(ours: &[f64], reference: &[f64]) -> Result<f64, CompareError> {
    if ours.len() != reference.len() {
        return Err(CompareError::Length { ours: ours.len(), reference: reference.len() });
    }
    let mut worst = 0.0f64;
    for (index, (&x, &y)) in ours.iter().zip(reference).enumerate() {
        if !(x.is_finite() && y.is_finite()) {
            return Err(CompareError::NonFinite { index, ours: x, reference: y });
        }
        worst = worst.max((x - y).abs());
    }
    Ok(worst)
}

/// max_i |ours_i - reference_i| / (1 + |reference_i|), with the same checks.
pub fn max_rel_diff(ours: &[f64], reference: &[f64]) -> Result<f64, CompareError> {
    max_abs_diff(ours, reference)?;
    Ok(ours.iter().zip(reference).map(|(x, y)| (x - y).abs() / (1.0 + y.abs())).fold(0.0, f64::max))
}

/// The largest of `values`, an error at the first that is not finite (the maximum of none is 0).
pub fn max_finite(values: impl IntoIterator<Item = f64>) -> Result<f64, CompareError> {
    let mut worst = 0.0f64;
    for (index, v) in values.into_iter().enumerate() {
        if !v.is_finite() {
            return Err(CompareError::NonFinite { index, ours: v, reference: 0.0 });
        }
        worst = worst.max(v);
    }
    Ok(worst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_and_infinity_are_errors_not_zero_errors() {
        assert_eq!(max_abs_diff(&[1.0, 2.0], &[1.5, 2.0]), Ok(0.5));
        let nan = max_abs_diff(&[f64::NAN, f64::NAN], &[0.0, 0.0]).unwrap_err();
        assert!(matches!(nan, CompareError::NonFinite { index: 0, .. }), "{nan}");
        assert!(max_abs_diff(&[0.0, 1.0], &[0.0, f64::INFINITY]).is_err(), "an infinite reference");
        assert!(max_rel_diff(&[0.0, f64::NAN], &[0.0, 1.0]).is_err());
        assert_eq!(max_abs_diff(&[1.0], &[1.0, 2.0]), Err(CompareError::Length { ours: 1, reference: 2 }));
        assert!(max_finite([0.1, f64::NAN, 3.0]).is_err());
        assert_eq!(max_finite([0.1, 3.0]), Ok(3.0));
        // What the fold with f64::max that this replaces made of an all-NaN vector:
        assert_eq!([f64::NAN, f64::NAN].iter().fold(0.0f64, |m, &x| m.max(x)), 0.0);
    }
}
