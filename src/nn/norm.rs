//! Gradient norms: the global norm of several gradient slices and clipping to it, shared by
//! the networks (for logs) and the optimisers (gradient clipping).

/// Euclidean norm of several gradient slices taken together (accumulated in f64).
pub fn global_norm(grads: &[&[f32]]) -> f32 {
    let sq: f64 = grads
        .iter()
        .flat_map(|g| g.iter())
        .map(|&x| f64::from(x) * f64::from(x))
        .sum();
    sq.sqrt() as f32
}

/// Scales all slices together so their global norm is at most `max_norm`; returns the norm
/// before clipping. A non-finite norm leaves the gradients unchanged (the caller should skip
/// the step; the returned value tells it so).
pub fn clip_global_norm(grads: &mut [&mut [f32]], max_norm: f32) -> f32 {
    let norm = {
        let views: Vec<&[f32]> = grads.iter().map(|g| &**g).collect();
        global_norm(&views)
    };
    if norm.is_finite() && norm > max_norm {
        let factor = max_norm / (norm + 1e-6);
        for g in grads.iter_mut() {
            g.iter_mut().for_each(|x| *x *= factor);
        }
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_scales_to_max_norm() {
        let mut a = vec![3.0f32, 0.0];
        let mut b = vec![4.0f32];
        let n = clip_global_norm(&mut [&mut a, &mut b], 1.0);
        assert!((n - 5.0).abs() < 1e-6);
        assert!((global_norm(&[&a, &b]) - 1.0).abs() < 1e-5);
        assert!((a[0] / b[0] - 0.75).abs() < 1e-6);
        // Below the threshold nothing changes.
        let mut c = vec![0.1f32];
        clip_global_norm(&mut [&mut c], 1.0);
        assert_eq!(c, vec![0.1]);
    }
}
