//! The Levenberg–Marquardt loop over any [`LeastSquaresProblem`], as MATLAB's trainlm
//! runs it: each epoch the normal equations at the current parameters, then steps
//! (JᵀJ + μI)·dw = Jᵀe solved by Cholesky, μ divided by `mu_dec` after a step that
//! lowers the error and multiplied by `mu_inc` until one does. Stops on the goal MSE, a
//! gradient below `min_grad`, μ above `mu_max`, `max_epochs`, or the validation error
//! rising `max_fail` epochs in a row (the best-validation parameters are kept).
//!
//! With `regularisation = "bayesian"` it is trainbr instead (Foresee and Hagan, 1997):
//! the objective is F = β·Σe² + α·Σw², each step solves (βJᵀJ + (α + μ)I)·dw = βJᵀe − αw,
//! and after it MacKay's evidence re-estimates the two (from α = 0, β = 1): γ = W − α·tr((βJᵀJ + αI)⁻¹) (the
//! effective number of parameters, of W), α = γ/(2Σw²), β = (N − γ)/(2Σe²). No early
//! stopping: the evidence, not a validation split, keeps the network from fitting the
//! noise (the validation error is still recorded).

use nalgebra::{DMatrix, DVector};

use super::config::{LmConfig, Regularisation};
use super::problem::LeastSquaresProblem;
use super::report::{LmReport, LmTiming};
use crate::estimator::model_file::Stop;

/// Minimises `problem` from its current parameters, which it is left at (the
/// best-validation ones when it has validation data); `progress(epoch, mse, μ)` is
/// called after every epoch.
pub fn solve<P: LeastSquaresProblem>(
    problem: &mut P,
    cfg: &LmConfig,
    progress: impl FnMut(usize, f64, f64),
) -> LmReport {
    match cfg.regularisation {
        Regularisation::None => solve_plain(problem, cfg, progress),
        Regularisation::Bayesian => solve_bayesian(problem, cfg, progress),
    }
}

/// trainlm: the mean squared error, early stopping on the validation data.
fn solve_plain<P: LeastSquaresProblem>(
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
        let stepped = step(problem, &jtj, &jte, &mut mu, &mut perf, P::mse, cfg);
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
        effective_params: None,
    }
}

/// The evidence's hyperparameters and the objective F = β·Σe² + α·Σw² they weigh.
#[derive(Copy, Clone, Debug)]
struct Evidence {
    alpha: f64,
    beta: f64,
    /// Effective number of parameters γ.
    gamma: f64,
}

impl Evidence {
    fn objective(&self, sse: f64, ssw: f64) -> f64 {
        self.beta * sse + self.alpha * ssw
    }

    /// α and β for γ, at the errors `sse` and weights `ssw` of `n` residuals. γ is kept
    /// below n so β stays positive.
    fn at(gamma: f64, sse: f64, ssw: f64, n: f64) -> Evidence {
        let gamma = gamma.min(n - 1.0).max(0.0);
        Evidence {
            alpha: if ssw > 0.0 { gamma / (2.0 * ssw) } else { 1.0 },
            beta: (n - gamma) / (2.0 * sse.max(f64::MIN_POSITIVE)),
            gamma,
        }
    }
}

fn sum_sq(w: &[f64]) -> f64 {
    w.iter().map(|x| x * x).sum()
}

/// trainbr: LM on β·Σe² + α·Σw², the two from the evidence after every step.
fn solve_bayesian<P: LeastSquaresProblem>(
    problem: &mut P,
    cfg: &LmConfig,
    mut progress: impl FnMut(usize, f64, f64),
) -> LmReport {
    let n = problem.residuals().max(2) as f64;
    let w = problem.params().len();
    let mut mse = problem.mse();
    // Foresee and Hagan's start: α = 0, β = 1, so the first step fits the data; the
    // evidence's α and β from there (with α = γ/(2Σw²) at the random weights, the decay
    // won over the error on the first steps and shrank small nets to a constant).
    let mut ev = Evidence {
        alpha: 0.0,
        beta: 1.0,
        gamma: w as f64,
    };
    let mut mu = cfg.mu;
    let (mut history, mut timing, mut epoch) = (Vec::new(), LmTiming::default(), 0);
    let stop = loop {
        if mse <= cfg.goal {
            break Stop::Goal;
        }
        if epoch >= cfg.max_epochs {
            break Stop::MaxEpochs;
        }
        epoch += 1;
        let (jtj, jte) = problem.normal_equations(&mut timing);
        let t_solve = std::time::Instant::now();
        let wv = DVector::from_column_slice(problem.params());
        // The regularised gradient, in the MSE's units: −2·(Jᵀe − (α/β)·w)/N.
        let rhs = &jte * ev.beta - &wv * ev.alpha;
        if 2.0 * rhs.norm() / (ev.beta * n) < cfg.min_grad {
            break Stop::MinGradient;
        }
        let mut perf = ev.objective(mse * n, sum_sq(problem.params()));
        let mut a = &jtj * ev.beta;
        for k in 0..w {
            a[(k, k)] += ev.alpha;
        }
        let objective = |p: &P| ev.objective(p.mse() * n, sum_sq(p.params()));
        let stepped = step(problem, &a, &rhs, &mut mu, &mut perf, objective, cfg);
        if stepped {
            // (A failed step leaves the parameters, and so the MSE, as they were.)
            mse = problem.mse();
            // γ from the Hessian of the step's epoch (trainbr's), α and β from it; with
            // α = 0 (the start) every parameter is effective, and JᵀJ may be singular.
            let gamma = if ev.alpha == 0.0 {
                Some(w as f64)
            } else {
                a.clone()
                    .cholesky()
                    .map(|c| w as f64 - ev.alpha * c.inverse().trace())
            };
            if let Some(gamma) = gamma {
                ev = Evidence::at(gamma, mse * n, sum_sq(problem.params()), n);
            }
        }
        timing.solve_s += t_solve.elapsed().as_secs_f64();
        let val_mse = problem.validation_mse();
        history.push((epoch, mse, val_mse.unwrap_or(0.0), mu));
        progress(epoch, mse, mu);
        if !stepped {
            break Stop::MuMax;
        }
    };
    LmReport {
        epochs: epoch,
        train_mse: mse,
        val_mse: problem.validation_mse().unwrap_or(0.0),
        best_epoch: epoch,
        stop,
        history,
        timing,
        effective_params: Some(ev.gamma),
    }
}

/// One epoch's step: (A + μI)·dw = rhs (trainlm: A = JᵀJ, rhs = Jᵀe; trainbr:
/// A = βJᵀJ + αI, rhs = βJᵀe − αw) tried with μ multiplied by `mu_inc` until a step
/// lowers `objective` below `perf` (taken, `perf` updated, μ multiplied by `mu_dec`) or μ
/// passes `mu_max`. True when a step was taken; the parameters are unchanged otherwise.
fn step<P: LeastSquaresProblem>(
    problem: &mut P,
    a: &DMatrix<f64>,
    rhs: &DVector<f64>,
    mu: &mut f64,
    perf: &mut f64,
    objective: impl Fn(&P) -> f64,
    cfg: &LmConfig,
) -> bool {
    while *mu <= cfg.mu_max {
        let mut m = a.clone();
        for k in 0..m.nrows() {
            m[(k, k)] += *mu;
        }
        if let Some(ch) = m.cholesky() {
            let dw = ch.solve(rhs);
            let old = problem.params().to_vec();
            for (w, d) in problem.params_mut().iter_mut().zip(dw.iter()) {
                *w += d;
            }
            let new_perf = objective(problem);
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
