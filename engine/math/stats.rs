//! Error statistics between a result and a reference.

/// Root-mean-square difference.
pub fn rmse(result: &[f32], reference: &[f32]) -> f64 {
    assert_eq!(
        result.len(),
        reference.len(),
        "rmse of slices of different lengths"
    );
    if result.is_empty() {
        return 0.0;
    }
    let sum: f64 = result
        .iter()
        .zip(reference)
        .map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2))
        .sum();
    (sum / result.len() as f64).sqrt()
}

/// RMSE divided by the reference's RMS value (0 when both are zero).
pub fn relative_rmse(result: &[f32], reference: &[f32]) -> f64 {
    let zeros = vec![0.0; reference.len()];
    let scale = rmse(reference, &zeros);
    let error = rmse(result, reference);
    if scale == 0.0 {
        if error == 0.0 {
            0.0
        } else {
            f64::INFINITY
        }
    } else {
        error / scale
    }
}

/// Peak signal-to-noise ratio in dB for signals whose peak is `peak` (∞ for identical data).
pub fn psnr(result: &[f32], reference: &[f32], peak: f64) -> f64 {
    let error = rmse(result, reference);
    if error == 0.0 {
        f64::INFINITY
    } else {
        20.0 * (peak / error).log10()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        assert_eq!(rmse(&[1.0, 3.0], &[1.0, 1.0]), 2f64.sqrt());
        assert!((relative_rmse(&[2.0, 2.0], &[1.0, 1.0]) - 1.0).abs() < 1e-12);
        assert!((psnr(&[0.1], &[0.0], 1.0) - 20.0).abs() < 1e-5);
        assert_eq!(psnr(&[0.5], &[0.5], 1.0), f64::INFINITY);
    }
}
