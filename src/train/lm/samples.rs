//! Training samples of a network: normalised inputs, row-major, and targets.

/// Samples: normalised inputs, row-major (`n_in` per row), and normalised targets.
#[derive(Clone, Debug, Default)]
pub struct Samples {
    /// Inputs, `targets.len()` rows of `n_in`.
    pub inputs: Vec<f64>,
    /// Targets.
    pub targets: Vec<f64>,
}

impl Samples {
    /// `n` random samples of a smooth 11-input function (the training bench's and the
    /// lm_split example's workload).
    pub fn synthetic(n: usize, rng: &mut impl rand::Rng) -> Samples {
        use rand::RngExt;
        let mut data = Samples::default();
        for _ in 0..n {
            let x: Vec<f64> = (0..11).map(|_| rng.random_range(-1.0..1.0)).collect();
            data.targets.push((x[0] * x[1]).sin() + 0.3 * x[2]);
            data.inputs.extend(x);
        }
        data
    }

    /// Row `i` of the inputs.
    pub(super) fn row(&self, i: usize, n_in: usize) -> &[f64] {
        &self.inputs[i * n_in..(i + 1) * n_in]
    }
}
