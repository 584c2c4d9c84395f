//! Levenberg–Marquardt training of an [`Mlp`], as MATLAB's trainlm does it.
//!
//! Each epoch: the Jacobian J of the outputs with respect to the parameters (by
//! back-propagation, one row per sample), JᵀJ and Jᵀe accumulated in chunks on all cores,
//! then steps (JᵀJ + μI)·dw = Jᵀe solved by Cholesky, μ divided by 10 after a step that
//! lowers the error and multiplied by 10 until one does. Stops on the goal MSE, a
//! gradient below min_grad, μ above μ_max, max epochs, or validation error rising
//! max_fail epochs in a row (the best-validation weights are kept). Not converging is a
//! [`Stop`] reason in the report, not an error.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::estimator::mlp::Mlp;

/// trainlm's settings, with its defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LmConfig {
    /// Initial μ.
    pub mu: f64,
    /// μ factor after a successful step.
    pub mu_dec: f64,
    /// μ factor after a failed step.
    pub mu_inc: f64,
    /// Largest μ before giving up.
    pub mu_max: f64,
    /// Stop when the training MSE reaches this.
    pub goal: f64,
    /// Stop when the gradient norm falls below this.
    pub min_grad: f64,
    /// Stop after this many epochs.
    pub max_epochs: usize,
    /// Stop after the validation error rose this many epochs in a row.
    pub max_fail: usize,
}

impl Default for LmConfig {
    fn default() -> Self {
        LmConfig {
            mu: 1e-3,
            mu_dec: 0.1,
            mu_inc: 10.0,
            mu_max: 1e10,
            goal: 0.0,
            min_grad: 1e-7,
            max_epochs: 1000,
            max_fail: 6,
        }
    }
}

pub use crate::estimator::model_file::Stop;

/// What training did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LmReport {
    /// Epochs run.
    pub epochs: usize,
    /// Final training MSE (normalised units).
    pub train_mse: f64,
    /// Validation MSE of the kept weights.
    pub val_mse: f64,
    /// Epoch of the kept weights.
    pub best_epoch: usize,
    /// Why it stopped.
    pub stop: Stop,
    /// (epoch, training MSE, validation MSE, μ) per epoch.
    pub history: Vec<(usize, f64, f64, f64)>,
    /// Where the time went (not part of the model file: it differs run to run).
    #[serde(skip)]
    pub timing: LmTiming,
}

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

    fn row(&self, i: usize, n_in: usize) -> &[f64] {
        &self.inputs[i * n_in..(i + 1) * n_in]
    }
}

/// Fixed number of sample groups: the per-group sums are added in group order, so the
/// result (and a whole training run) is bit-identical whatever the core count.
const GROUPS: usize = 16;
/// Jacobian rows per matrix product.
const BLOCK: usize = 1024;
/// Column blocks of the symmetric JᵀJ product.
const COL_BLOCKS: usize = 4;

/// Worker threads of training; 0: one per core.
static THREADS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Sets the worker threads of training (0: one per core, the default). Results do not
/// depend on it: the [`GROUPS`] sums are added in group order whatever thread ran them.
pub fn set_threads(n: usize) {
    THREADS.store(n, std::sync::atomic::Ordering::Relaxed);
}

/// `f` over the [`GROUPS`] contiguous sample ranges of `n`, on the worker threads;
/// results in group order.
fn per_group<T: Send>(n: usize, f: impl Fn(std::ops::Range<usize>) -> T + Sync) -> Vec<T> {
    let ranges: Vec<_> = (0..GROUPS)
        .map(|g| n * g / GROUPS..n * (g + 1) / GROUPS)
        .collect();
    let threads = match THREADS.load(std::sync::atomic::Ordering::Relaxed) {
        0 => std::thread::available_parallelism().map_or(1, |t| t.get()),
        n => n,
    }
    .min(GROUPS);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut slots: Vec<Option<T>> = (0..GROUPS).map(|_| None).collect();
    std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let g = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        if g >= GROUPS {
                            break done;
                        }
                        done.push((g, f(ranges[g].clone())));
                    }
                })
            })
            .collect();
        for w in workers {
            for (g, t) in w.join().expect("training worker thread") {
                slots[g] = Some(t);
            }
        }
    });
    slots
        .into_iter()
        .map(|s| s.expect("every group ran"))
        .collect()
}

fn mse(net: &Mlp, data: &Samples) -> f64 {
    if data.targets.is_empty() {
        return 0.0;
    }
    let n = net.n_in;
    let s: f64 = per_group(data.targets.len(), |r| {
        r.map(|i| (data.targets[i] - net.forward(data.row(i, n))).powi(2))
            .sum::<f64>()
    })
    .into_iter()
    .sum();
    s / data.targets.len() as f64
}

/// CPU time of one epoch's parts, s (summed over threads).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LmTiming {
    /// Back-propagating the Jacobian rows.
    pub jacobian_s: f64,
    /// Accumulating JᵀJ and Jᵀe.
    pub jtj_s: f64,
    /// Cholesky solves and the trial-step errors (wall time).
    pub solve_s: f64,
}

/// JᵀJ (row-major, p × p) and Jᵀe over all samples, in blocks of [`BLOCK`] Jacobian
/// rows, one cache-blocked matrix product (matrixmultiply's dgemm) per block.
fn normal_equations(
    net: &Mlp,
    data: &Samples,
    timing: &mut LmTiming,
) -> (DMatrix<f64>, DVector<f64>) {
    let p = net.params.len();
    let parts = per_group(data.targets.len(), |range| {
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
                let y =
                    net.forward_with_gradient(data.row(i, net.n_in), &mut j[r * p..(r + 1) * p]);
                e[r] = data.targets[i] - y;
            }
            let t1 = std::time::Instant::now();
            // JᵀJ is symmetric: only its upper column-block pairs are multiplied, then
            // mirrored (10 of 16 blocks for 4 column blocks).
            for bi in 0..COL_BLOCKS {
                let (r0, r1) = (p * bi / COL_BLOCKS, p * (bi + 1) / COL_BLOCKS);
                for bj in bi..COL_BLOCKS {
                    let (c0, c1) = (p * bj / COL_BLOCKS, p * (bj + 1) / COL_BLOCKS);
                    // SAFETY: the pointers and strides describe columns r0..r1 and c0..c1
                    // of `j` (rows × p, row-major), read as a transpose and as is, and
                    // the block (r0.., c0..) of `jtj` (p × p, row-major); all in bounds.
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
        (jtj, jte, t_jac, t_jtj)
    });
    let mut jtj = vec![0.0; p * p];
    let mut jte = DVector::<f64>::zeros(p);
    for (a, b, t_jac, t_jtj) in parts {
        for (x, y) in jtj.iter_mut().zip(&a) {
            *x += y;
        }
        for (x, y) in jte.iter_mut().zip(&b) {
            *x += y;
        }
        timing.jacobian_s += t_jac;
        timing.jtj_s += t_jtj;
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

/// Trains `net` in place on `train`, early-stopping on `val`; `progress(epoch, mse, μ)`
/// is called after every epoch.
pub fn train(
    net: &mut Mlp,
    train: &Samples,
    val: &Samples,
    cfg: &LmConfig,
    mut progress: impl FnMut(usize, f64, f64),
) -> LmReport {
    let mut mu = cfg.mu;
    let mut perf = mse(net, train);
    let mut best = (mse(net, val), net.params.clone(), 0usize);
    let mut fails = 0;
    let mut history = Vec::new();
    let n = train.targets.len().max(1) as f64;
    let mut epoch = 0;
    let mut timing = LmTiming::default();
    let stop = loop {
        if perf <= cfg.goal {
            break Stop::Goal;
        }
        if epoch >= cfg.max_epochs {
            break Stop::MaxEpochs;
        }
        epoch += 1;
        let (jtj, jte) = normal_equations(net, train, &mut timing);
        let t_solve = std::time::Instant::now();
        // Gradient of the MSE: −2·Jᵀe/N.
        if 2.0 * jte.norm() / n < cfg.min_grad {
            break Stop::MinGradient;
        }
        let mut stepped = false;
        while mu <= cfg.mu_max {
            let mut a = jtj.clone();
            for k in 0..a.nrows() {
                a[(k, k)] += mu;
            }
            if let Some(ch) = a.cholesky() {
                let dw = ch.solve(&jte);
                let old = net.params.clone();
                for (w, d) in net.params.iter_mut().zip(dw.iter()) {
                    *w += d;
                }
                let new_perf = mse(net, train);
                if new_perf < perf {
                    perf = new_perf;
                    mu *= cfg.mu_dec;
                    stepped = true;
                    break;
                }
                net.params = old;
            }
            mu *= cfg.mu_inc;
        }
        timing.solve_s += t_solve.elapsed().as_secs_f64();
        let val_mse = mse(net, val);
        history.push((epoch, perf, val_mse, mu));
        progress(epoch, perf, mu);
        if !stepped {
            break Stop::MuMax;
        }
        if !val.targets.is_empty() {
            if val_mse < best.0 {
                best = (val_mse, net.params.clone(), epoch);
                fails = 0;
            } else {
                fails += 1;
                if fails >= cfg.max_fail {
                    break Stop::ValidationStop;
                }
            }
        }
    };
    if !val.targets.is_empty() {
        net.params = best.1;
    }
    LmReport {
        epochs: epoch,
        train_mse: mse(net, train),
        val_mse: mse(net, val),
        best_epoch: if val.targets.is_empty() {
            epoch
        } else {
            best.2
        },
        stop,
        history,
        timing,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
            let start = mse(&net, &tr);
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
        let (jtj, jte) = normal_equations(&net, &tr, &mut LmTiming::default());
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
}
