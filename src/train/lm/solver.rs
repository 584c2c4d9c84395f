//! The Levenberg–Marquardt loop over any [`LeastSquaresProblem`], as MATLAB's trainlm
//! runs it: each epoch the normal equations at the current parameters, then steps
//! (JᵀJ + μI)·dw = Jᵀe solved by Cholesky, μ divided by `mu_dec` after a step that
//! lowers the error and multiplied by `mu_inc` until one does. Stops on the goal MSE, a
//! gradient below `min_grad`, μ above `mu_max`, `max_epochs`, or the validation error
//! rising `max_fail` epochs in a row (the best-validation parameters are kept).

use nalgebra::{DMatrix, DVector};

use super::config::LmConfig;
use super::problem::LeastSquaresProblem;
use super::report::{LmReport, LmTiming};
use crate::estimator::model_file::Stop;

/// Minimises `problem` from its current parameters, which it is left at (the
/// best-validation ones when it has validation data); `progress(epoch, mse, μ)` is
/// called after every epoch.
pub fn solve<P: LeastSquaresProblem>(
    problem: &mut P,
    cfg: &LmConfig,
    mut progress: impl FnMut(usize, f64, f64),
) -> LmReport {
    let mut mu = cfg.mu;
    let mut perf = problem.mse();
    let mut best = Best::start(problem);
    let mut history = Vec::new();
    let n = problem.residuals().max(1) as f64;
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
        let (jtj, jte) = problem.normal_equations(&mut timing);
        let t_solve = std::time::Instant::now();
        // Gradient of the MSE: −2·Jᵀe/N.
        if 2.0 * jte.norm() / n < cfg.min_grad {
            break Stop::MinGradient;
        }
        let stepped = step(problem, &jtj, &jte, &mut mu, &mut perf, cfg);
        timing.solve_s += t_solve.elapsed().as_secs_f64();
        let val_mse = problem.validation_mse();
        history.push((epoch, perf, val_mse.unwrap_or(0.0), mu));
        progress(epoch, perf, mu);
        if !stepped {
            break Stop::MuMax;
        }
        if let Some(v) = val_mse
            && best.rose(v, problem, epoch, cfg.max_fail)
        {
            break Stop::ValidationStop;
        }
    };
    if best.validated {
        problem.params_mut().copy_from_slice(&best.params);
    }
    LmReport {
        epochs: epoch,
        train_mse: problem.mse(),
        val_mse: problem.validation_mse().unwrap_or(0.0),
        best_epoch: if best.validated { best.epoch } else { epoch },
        stop,
        history,
        timing,
    }
}

/// One epoch's step: (JᵀJ + μI)·dw = Jᵀe tried with μ multiplied by `mu_inc` until a
/// step lowers the MSE `perf` (taken, `perf` updated, μ multiplied by `mu_dec`) or μ
/// passes `mu_max`. True when a step was taken; the parameters are unchanged otherwise.
fn step<P: LeastSquaresProblem>(
    problem: &mut P,
    jtj: &DMatrix<f64>,
    jte: &DVector<f64>,
    mu: &mut f64,
    perf: &mut f64,
    cfg: &LmConfig,
) -> bool {
    while *mu <= cfg.mu_max {
        let mut a = jtj.clone();
        for k in 0..a.nrows() {
            a[(k, k)] += *mu;
        }
        if let Some(ch) = a.cholesky() {
            let dw = ch.solve(jte);
            let old = problem.params().to_vec();
            for (w, d) in problem.params_mut().iter_mut().zip(dw.iter()) {
                *w += d;
            }
            let new_perf = problem.mse();
            if new_perf < *perf {
                *perf = new_perf;
                *mu *= cfg.mu_dec;
                return true;
            }
            problem.params_mut().copy_from_slice(&old);
        }
        *mu *= cfg.mu_inc;
    }
    false
}

/// Early stopping: the best validation error so far, its parameters and epoch, and the
/// epochs since it.
struct Best {
    /// The problem has validation data (else nothing here is used).
    validated: bool,
    mse: f64,
    params: Vec<f64>,
    epoch: usize,
    fails: usize,
}

impl Best {
    /// The starting point: epoch 0, the initial parameters.
    fn start<P: LeastSquaresProblem>(problem: &P) -> Best {
        let v = problem.validation_mse();
        Best {
            validated: v.is_some(),
            mse: v.unwrap_or(0.0),
            params: problem.params().to_vec(),
            epoch: 0,
            fails: 0,
        }
    }

    /// Takes `epoch`'s validation error `v`; true when it has not improved on the best
    /// for `max_fail` epochs in a row.
    fn rose<P: LeastSquaresProblem>(
        &mut self,
        v: f64,
        problem: &P,
        epoch: usize,
        max_fail: usize,
    ) -> bool {
        if v < self.mse {
            self.mse = v;
            self.params = problem.params().to_vec();
            self.epoch = epoch;
            self.fails = 0;
            false
        } else {
            self.fails += 1;
            self.fails >= max_fail
        }
    }
}
