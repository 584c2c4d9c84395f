//! What the Levenberg–Marquardt solver minimises: a least-squares problem, after
//! rust-cv/levenberg-marquardt's `LeastSquaresProblem` (parameters, residuals,
//! Jacobian). The residuals and the Jacobian are asked for as the solver uses them —
//! the mean squared residual and the normal equations JᵀJ, Jᵀe — so a problem with many
//! samples never forms J (samples × parameters) whole. A problem may also carry an
//! independent validation error, for early stopping.

use nalgebra::{DMatrix, DVector};

use super::report::LmTiming;

/// A least-squares problem: parameters w, residuals e(w) = target − model(w), and their
/// Jacobian J (of the model's outputs, so a step solves (JᵀJ + μI)·dw = Jᵀe).
pub trait LeastSquaresProblem {
    /// The current parameters.
    fn params(&self) -> &[f64];

    /// The parameters, to change in place.
    fn params_mut(&mut self) -> &mut [f64];

    /// Number of residuals (the MSE's and the gradient's denominator).
    fn residuals(&self) -> usize;

    /// Mean squared residual at the current parameters (0 without residuals).
    fn mse(&self) -> f64;

    /// JᵀJ (parameters × parameters) and Jᵀe at the current parameters; the time spent
    /// on J and on the products is added to `timing`.
    fn normal_equations(&self, timing: &mut LmTiming) -> (DMatrix<f64>, DVector<f64>);

    /// Mean squared error on the validation data at the current parameters; None
    /// without validation data (no early stopping).
    fn validation_mse(&self) -> Option<f64>;
}
