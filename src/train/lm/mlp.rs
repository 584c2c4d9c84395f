//! The network's least-squares problem: an [`Mlp`]'s parameters, its residuals on the
//! training samples and their Jacobian (by back-propagation, one row per sample), JᵀJ
//! and Jᵀe accumulated in blocks on the worker threads; the validation samples for
//! early stopping. [`train`] is trainlm: this problem through the [`solve`]r.

use nalgebra::{DMatrix, DVector};

use super::config::LmConfig;
use super::parallel::per_group;
use super::problem::LeastSquaresProblem;
use super::report::{LmReport, LmTiming};
use super::samples::Samples;
use super::solver::solve;
use crate::estimator::mlp::Mlp;

/// Jacobian rows per matrix product.
const BLOCK: usize = 1024;
/// Column blocks of the symmetric JᵀJ product.
const COL_BLOCKS: usize = 4;

/// Trains `net` in place on `train`, early-stopping on `val`; `progress(epoch, mse, μ)`
/// is called after every epoch.
pub fn train(
    net: &mut Mlp,
    train: &Samples,
    val: &Samples,
    cfg: &LmConfig,
    progress: impl FnMut(usize, f64, f64),
) -> LmReport {
    let mut problem = MlpProblem {
        net,
        train,
        val,
        threads: cfg.threads,
    };
    solve(&mut problem, cfg, progress)
}

/// An [`Mlp`] fitted to training samples, with validation samples (none: no early
/// stopping), its sums on `threads` worker threads (0: one per core).
pub struct MlpProblem<'a> {
    /// The network, changed in place.
    pub net: &'a mut Mlp,
    /// The samples the residuals are of.
    pub train: &'a Samples,
    /// The validation samples.
    pub val: &'a Samples,
    /// Worker threads.
    pub threads: usize,
}

impl LeastSquaresProblem for MlpProblem<'_> {
    fn params(&self) -> &[f64] {
        &self.net.params
    }

    fn params_mut(&mut self) -> &mut [f64] {
        &mut self.net.params
    }

    fn residuals(&self) -> usize {
        self.train.targets.len()
    }

    fn mse(&self) -> f64 {
        mse(self.net, self.train, self.threads)
    }

    fn normal_equations(&self, timing: &mut LmTiming) -> (DMatrix<f64>, DVector<f64>) {
        normal_equations(self.net, self.train, self.threads, timing)
    }

    fn validation_mse(&self) -> Option<f64> {
        (!self.val.targets.is_empty()).then(|| mse(self.net, self.val, self.threads))
    }
}

/// Mean squared error of `net` on `data` (0 without samples).
fn mse(net: &Mlp, data: &Samples, threads: usize) -> f64 {
    if data.targets.is_empty() {
        return 0.0;
    }
    let n = net.n_in;
    let s: f64 = per_group(threads, data.targets.len(), |r| {
        r.map(|i| (data.targets[i] - net.forward(data.row(i, n))).powi(2))
            .sum::<f64>()
    })
    .into_iter()
    .sum();
    s / data.targets.len() as f64
}

/// One group's share of the normal equations: JᵀJ (row-major, p × p, upper column
/// blocks only), Jᵀe, and the seconds spent on J and on the products.
struct GroupSums {
    jtj: Vec<f64>,
    jte: Vec<f64>,
    t_jac: f64,
    t_jtj: f64,
}

/// JᵀJ (p × p) and Jᵀe over all samples, in blocks of [`BLOCK`] Jacobian rows, one
/// cache-blocked matrix product (matrixmultiply's dgemm) per block.
fn normal_equations(
    net: &Mlp,
    data: &Samples,
    threads: usize,
    timing: &mut LmTiming,
) -> (DMatrix<f64>, DVector<f64>) {
    let p = net.params.len();
    let parts = per_group(threads, data.targets.len(), |range| {
        group_sums(net, data, range)
    });
    let mut jtj = vec![0.0; p * p];
    let mut jte = DVector::<f64>::zeros(p);
    for part in parts {
        for (x, y) in jtj.iter_mut().zip(&part.jtj) {
            *x += y;
        }
        for (x, y) in jte.iter_mut().zip(&part.jte) {
            *x += y;
        }
        timing.jacobian_s += part.t_jac;
        timing.jtj_s += part.t_jtj;
    }
    // Mirror the upper blocks into the lower triangle.
    let mut m = DMatrix::from_row_slice(p, p, &jtj);
    for r in 0..p {
        for c in 0..r {
            m[(r, c)] = m[(c, r)];
        }
    }
    (m, jte)
}

/// The normal equations' sums over the samples `range`, [`BLOCK`] Jacobian rows at a
/// time.
fn group_sums(net: &Mlp, data: &Samples, range: std::ops::Range<usize>) -> GroupSums {
    let p = net.params.len();
    let mut jtj = vec![0.0; p * p];
    let mut jte = vec![0.0; p];
    let mut j = vec![0.0; BLOCK * p];
    let mut e = vec![0.0; BLOCK];
    let (mut t_jac, mut t_jtj) = (0.0, 0.0);
    let mut start = range.start;
    while start < range.end {
        let rows = (range.end - start).min(BLOCK);
        let t0 = std::time::Instant::now();
        for r in 0..rows {
            let i = start + r;
            let y = net.forward_with_gradient(data.row(i, net.n_in), &mut j[r * p..(r + 1) * p]);
            e[r] = data.targets[i] - y;
        }
        let t1 = std::time::Instant::now();
        add_jtj(&j, rows, p, &mut jtj);
        for r in 0..rows {
            let row = &j[r * p..(r + 1) * p];
            for (acc, g) in jte.iter_mut().zip(row) {
                *acc += g * e[r];
            }
        }
        t_jac += (t1 - t0).as_secs_f64();
        t_jtj += t1.elapsed().as_secs_f64();
        start += rows;
    }
    GroupSums {
        jtj,
        jte,
        t_jac,
        t_jtj,
    }
}

/// Adds JᵀJ of the first `rows` rows of `j` (row-major, `p` columns) to `jtj` (p × p,
/// row-major). JᵀJ is symmetric: only its upper column-block pairs are multiplied (10 of
/// 16 blocks for 4 column blocks); the caller mirrors them.
fn add_jtj(j: &[f64], rows: usize, p: usize, jtj: &mut [f64]) {
    assert!(j.len() >= rows * p && jtj.len() >= p * p);
    for bi in 0..COL_BLOCKS {
        let (r0, r1) = (p * bi / COL_BLOCKS, p * (bi + 1) / COL_BLOCKS);
        for bj in bi..COL_BLOCKS {
            let (c0, c1) = (p * bj / COL_BLOCKS, p * (bj + 1) / COL_BLOCKS);
            // SAFETY: the pointers and strides describe columns r0..r1 and c0..c1 of
            // `j` (rows × p, row-major; checked above), read as a transpose and as is,
            // and the block (r0.., c0..) of `jtj` (p × p, row-major); all in bounds.
            unsafe {
                matrixmultiply::dgemm(
                    r1 - r0,
                    rows,
                    c1 - c0,
                    1.0,
                    j.as_ptr().add(r0),
                    1,
                    p as isize,
                    j.as_ptr().add(c0),
                    p as isize,
                    1,
                    1.0,
                    jtj.as_mut_ptr().add(r0 * p + c0),
                    p as isize,
                    1,
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::model_file::Stop;
    use rand::{RngExt, SeedableRng};

    fn data(n: usize, seed: u64) -> Samples {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut s = Samples::default();
        for _ in 0..n {
            let (a, b): (f64, f64) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            s.inputs.extend([a, b]);
            s.targets.push(0.8 * (2.0 * a).sin() * b);
        }
        s
    }

    #[test]
    fn fits_a_smooth_function_and_is_deterministic() {
        let (tr, va) = (data(600, 1), data(200, 2));
        let cfg = LmConfig {
            max_epochs: 200,
            ..LmConfig::default()
        };
        let run = || {
            let mut net = Mlp::random(2, 8, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
            let start = mse(&net, &tr, 0);
            let report = train(&mut net, &tr, &va, &cfg, |_, _, _| {});
            (start, report, net)
        };
        let (start, r, net) = run();
        assert!(
            r.train_mse < 1e-4 && r.train_mse < start / 1000.0,
            "mse {} from {start}: {:?}",
            r.train_mse,
            r.stop
        );
        assert!(r.val_mse < 2e-4, "validation mse {}", r.val_mse);
        let (_, r2, net2) = run();
        assert_eq!(net.params, net2.params, "training is not deterministic");
        assert_eq!(r.history, r2.history);
    }

    #[test]
    fn normal_equations_match_a_direct_computation() {
        let tr = data(1500, 3);
        let net = Mlp::random(2, 5, &mut rand_chacha::ChaCha8Rng::seed_from_u64(4));
        let (jtj, jte) = normal_equations(&net, &tr, 0, &mut LmTiming::default());
        let p = net.params.len();
        let mut j = DMatrix::<f64>::zeros(tr.targets.len(), p);
        let mut e = DVector::<f64>::zeros(tr.targets.len());
        let mut g = vec![0.0; p];
        for i in 0..tr.targets.len() {
            e[i] = tr.targets[i] - net.forward_with_gradient(tr.row(i, 2), &mut g);
            for k in 0..p {
                j[(i, k)] = g[k];
            }
        }
        assert!((jtj - j.transpose() * &j).amax() < 1e-9);
        assert!((jte - j.transpose() * e).amax() < 1e-9);
    }

    #[test]
    fn stops_on_validation_failures_keeping_the_best_weights() {
        // Tiny noisy training set, larger net: it overfits and validation stops it.
        let mut tr = data(40, 5);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        for t in &mut tr.targets {
            *t += rng.random_range(-0.2..0.2);
        }
        let va = data(300, 7);
        let mut net = Mlp::random(2, 20, &mut rand_chacha::ChaCha8Rng::seed_from_u64(8));
        let r = train(&mut net, &tr, &va, &LmConfig::default(), |_, _, _| {});
        assert_eq!(r.stop, Stop::ValidationStop, "{r:?}");
        let best = r.history.iter().map(|h| h.2).fold(f64::INFINITY, f64::min);
        assert!(
            (r.val_mse - best).abs() < 1e-12,
            "kept weights are not the best-validation ones"
        );
        assert_eq!(r.epochs - r.best_epoch, 6);
    }

    /// trainbr on noisy samples of the function above (a 2-20-1 net: 81 parameters, 300
    /// samples): the evidence keeps far fewer than all parameters effective, and the
    /// net run to the epoch limit without early stopping generalises better than
    /// trainlm run as long, and as well as trainlm stopped early. Measured: held-out
    /// MSE 0.0012 (γ 16.0), 0.0046, 0.0012. (With fewer samples than parameters, 40,
    /// the evidence shrinks the net to near a constant: 0.143 against 0.009 stopped
    /// early; MacKay's approximation needs N well above W, as the ensembles have.)
    #[test]
    fn bayesian_regularisation_fits_the_signal_not_the_noise() {
        use super::super::config::Regularisation;
        let mut tr = data(300, 5);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        for t in &mut tr.targets {
            *t += rng.random_range(-0.2..0.2);
        }
        let va = data(300, 7);
        let none = Samples::default();
        let run = |regularisation, val: &Samples| {
            let cfg = LmConfig {
                max_epochs: 300,
                regularisation,
                ..LmConfig::default()
            };
            let mut net = Mlp::random(2, 20, &mut rand_chacha::ChaCha8Rng::seed_from_u64(8));
            let r = train(&mut net, &tr, val, &cfg, |_, _, _| {});
            (mse(&net, &va, 0), r)
        };
        let (br, r) = run(Regularisation::Bayesian, &va);
        let (plain, _) = run(Regularisation::None, &none);
        let (stopped, _) = run(Regularisation::None, &va);
        let gamma = r.effective_params.expect("trainbr reports γ");
        eprintln!(
            "held-out mse: trainbr {br:.4} (gamma {gamma:.1} of 81), trainlm to the end {plain:.4}, stopped early {stopped:.4}"
        );
        assert!(gamma > 10.0 && gamma < 25.0, "γ {gamma}");
        assert_ne!(r.stop, Stop::ValidationStop);
        assert!(br < 0.5 * plain, "trainbr {br} against trainlm {plain}");
        assert!(
            br < 1.2 * stopped,
            "trainbr {br} against early stopping {stopped}"
        );
    }
}
