//! Adam with L2 weight decay (PyTorch `Adam(weight_decay)` semantics), on host tensors.

use candle_core::{Tensor, Var};

/// Adam's hyper-parameters (PyTorch defaults).
pub const BETA1: f32 = 0.9;
/// Second-moment decay.
pub const BETA2: f32 = 0.999;
/// Denominator epsilon.
pub const ADAM_EPS: f32 = 1e-8;

/// Adam with PyTorch's `Adam(weight_decay)` update, on host copies of the parameters:
/// `g += wd·p; m = β1 m + (1−β1) g; v = β2 v + (1−β2) g²;`
/// `p −= lr/(1−β1ᵗ) · m / (sqrt(v)/sqrt(1−β2ᵗ) + eps)`.
#[derive(Clone, Debug)]
pub struct Adam {
    /// Weight decay.
    pub weight_decay: f32,
    step: i32,
    /// Per parameter: (value, first moment, second moment).
    state: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)>,
}

impl Adam {
    /// State for `vars` (their current values are the starting point).
    ///
    /// # Errors
    /// candle's.
    pub fn new(vars: &[&Var], weight_decay: f32) -> candle_core::Result<Self> {
        let state = vars
            .iter()
            .map(|v| {
                let p = v.as_tensor().flatten_all()?.to_vec1::<f32>()?;
                let n = p.len();
                Ok((p, vec![0.0; n], vec![0.0; n]))
            })
            .collect::<candle_core::Result<_>>()?;
        Ok(Self { weight_decay, step: 0, state })
    }

    /// One update of every parameter with its gradient (`grads[i]` flat, as `vars[i]`; a
    /// parameter without a gradient is left alone, as in PyTorch).
    ///
    /// # Errors
    /// candle's, or a gradient of the wrong length.
    pub fn step(&mut self, vars: &[&Var], grads: &[Option<Vec<f32>>], lr: f64) -> candle_core::Result<()> {
        self.step += 1;
        let bias1 = 1.0 - BETA1.powi(self.step);
        let bias2_sqrt = (1.0 - BETA2.powi(self.step)).sqrt();
        let step_size = lr as f32 / bias1;
        for ((var, grad), (p, m, v)) in vars.iter().zip(grads).zip(&mut self.state) {
            let Some(grad) = grad else { continue };
            if grad.len() != p.len() {
                return Err(candle_core::Error::Msg(format!("gradient of {} values for {}", grad.len(), p.len())));
            }
            for (((p, m), v), &g) in p.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(grad) {
                let g = g + self.weight_decay * *p;
                *m = BETA1 * *m + (1.0 - BETA1) * g;
                *v = BETA2 * *v + (1.0 - BETA2) * g * g;
                *p -= step_size * *m / (v.sqrt() / bias2_sqrt + ADAM_EPS);
            }
            var.set(&Tensor::from_slice(p, var.shape(), var.device())?)?;
        }
        Ok(())
    }
}
