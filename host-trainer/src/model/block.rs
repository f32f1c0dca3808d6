//! One residual block, `z + LN_f(z · T)`, as a single fused candle op with a hand-written
//! backward pass.
//!
//! Composed of candle's ops, a block costs a matmul, about ten elementwise passes for the
//! LayerNorm over the strided feature axis of `[B][27][50]` and the residual add forward, and
//! in backward each of those ops' gradients plus candle's gradient accumulation (a zero tensor
//! and an add per use) — about 30 full-size tensors per block, most of the training time. This
//! op allocates two tensors forward (`u = z·T`, kept for the backward pass, and the output)
//! and computes the backward pass with two matmuls and one pass over the values.
//!
//! Its forward computes what `intentmotion_core` does for one block (`Matrix::apply`, then
//! `norm::add_layer_norm`: biased variance, `eps` = [`LN_EPS`], the same rounding order);
//! tests check it, and its gradients against the same block composed of candle ops.

use std::sync::Mutex;

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp3, Error, Layout, Result, Shape, Storage, Tensor};
use intentmotion_core::norm::LN_EPS;
use intentmotion_core::{FEATURES, FRAMES_IN};

/// `z + LN_f(z · temporal)`, the LayerNorm with gain `norm[0]` and offset `norm[1]`.
///
/// Shapes: `z` `[B, 27, 50]`, `temporal` `[50, 50]` (input-major), `norm` `[2, 27]`;
/// result `[B, 27, 50]`.
pub fn block(z: &Tensor, temporal: &Tensor, norm: &Tensor) -> Result<Tensor> {
    z.apply_op3(temporal, norm, ResidualBlock::default())
}

/// The op of one forward call. It keeps `u = z · T` from its forward pass for its backward
/// pass (as an autograd framework keeps a saved tensor), so the backward pass needs no fourth
/// matmul; a second backward pass recomputes it.
#[derive(Default)]
struct ResidualBlock {
    /// `u` `[B·27][50]`, set by the forward pass, taken by the first backward pass.
    saved_u: Mutex<Option<Vec<f32>>>,
}

/// Values per normalised group (features) and groups per sample (DCT coefficients).
const F: usize = FEATURES;
const K: usize = FRAMES_IN;

/// Per-column statistics of one sample `u[27][50]`: `mean[k]` and `inv_std[k]`.
fn statistics(u: &[f32]) -> ([f32; K], [f32; K]) {
    const N: f32 = F as f32;
    let mut mean = [0.0f32; K];
    for row in u.chunks_exact(K) {
        for (m, &x) in mean.iter_mut().zip(row) {
            *m += x;
        }
    }
    for m in &mut mean {
        *m /= N;
    }
    let mut inv_std = [0.0f32; K];
    for row in u.chunks_exact(K) {
        for ((v, &x), &m) in inv_std.iter_mut().zip(row).zip(&mean) {
            let d = x - m;
            *v += d * d;
        }
    }
    for v in &mut inv_std {
        *v = 1.0 / (*v / N + LN_EPS).sqrt();
    }
    (mean, inv_std)
}

/// The f32 values of a contiguous CPU tensor region.
fn values<'a>(storage: &'a CpuStorage, layout: &Layout, what: &str) -> Result<&'a [f32]> {
    let CpuStorage::F32(data) = storage else {
        return Err(Error::Msg(format!("residual block: {what} must be f32")));
    };
    let (start, end) =
        layout.contiguous_offsets().ok_or_else(|| Error::Msg(format!("residual block: {what} must be contiguous")))?;
    data.get(start..end).ok_or_else(|| Error::Msg(format!("residual block: {what} is out of bounds")))
}

/// Checks `z` is `[B, 27, 50]`, `temporal` `[50, 50]` and `norm` `[2, 27]`.
fn check_shapes(z: &Shape, temporal: &Shape, norm: &Shape) -> Result<()> {
    let ok = matches!(z.dims(), [_, f, k] if *f == F && *k == K) && temporal.dims() == [K, K] && norm.dims() == [2, F];
    if ok { Ok(()) } else { Err(Error::Msg(format!("residual block: shapes {z:?}, {temporal:?}, {norm:?}"))) }
}

/// Runs `f` on the values of `t` (made contiguous first).
fn with_values<R>(t: &Tensor, what: &str, f: impl FnOnce(&[f32]) -> Result<R>) -> Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    match &*storage {
        Storage::Cpu(cpu) => f(values(cpu, layout, what)?),
        _ => Err(Error::Msg("the residual block runs on the CPU only".into())),
    }
}

/// `(gain, offset)` from the `[2, 27]` norm parameters.
fn gain_offset(norm: &[f32]) -> Result<([f32; F], [f32; F])> {
    let bad = || Error::Msg("residual block: norm must have 2 × 27 values".into());
    let (gain, offset) = norm.split_at_checked(F).ok_or_else(bad)?;
    Ok((gain.try_into().map_err(|_| bad())?, offset.try_into().map_err(|_| bad())?))
}

impl CustomOp3 for ResidualBlock {
    fn name(&self) -> &'static str {
        "residual-block"
    }

    fn cpu_fwd(
        &self,
        s_z: &CpuStorage,
        l_z: &Layout,
        s_t: &CpuStorage,
        l_t: &Layout,
        s_norm: &CpuStorage,
        l_norm: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        check_shapes(l_z.shape(), l_t.shape(), l_norm.shape())?;
        let rows = l_z.shape().elem_count() / K;
        // u = z · T: (B·27, 50) @ (50, 50)
        let flat = Layout::contiguous_with_offset((rows, K), l_z.start_offset());
        let u_storage = s_z.matmul(s_t, (1, rows, K, K), &flat, l_t)?;
        let u = values(&u_storage, &Layout::contiguous((rows, K)), "z·T")?;
        let z = values(s_z, l_z, "z")?;
        let (gain, offset) = gain_offset(values(s_norm, l_norm, "norm")?)?;
        let mut out = Vec::with_capacity(z.len());
        // out, z, u: [B][27][50]
        for (u, z) in u.chunks_exact(F * K).zip(z.chunks_exact(F * K)) {
            let (mean, inv_std) = statistics(u);
            for ((u_row, z_row), (&a, &b)) in u.chunks_exact(K).zip(z.chunks_exact(K)).zip(gain.iter().zip(&offset)) {
                let columns = u_row.iter().zip(z_row).zip(mean.iter().zip(&inv_std));
                out.extend(columns.map(|((&x, &z), (&m, &s))| z + ((x - m) * s * a + b)));
            }
        }
        if let (Ok(mut saved), CpuStorage::F32(u)) = (self.saved_u.lock(), u_storage) {
            *saved = Some(u);
        }
        Ok((CpuStorage::F32(out), l_z.shape().clone()))
    }

    /// With `g` the gradient of the output and `d_u` that of `u = z·T` (see [`backward`]):
    /// `d_z = g + d_u · Tᵀ`, `d_T = zᵀ · d_u`.
    fn bwd(
        &self,
        z: &Tensor,
        temporal: &Tensor,
        norm: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        check_shapes(z.shape(), temporal.shape(), norm.shape())?;
        if grad.shape() != z.shape() {
            return Err(Error::Msg(format!("residual block: gradient shape {:?}", grad.shape())));
        }
        let rows = z.elem_count() / K;
        let (z, temporal) = (z.detach().reshape((rows, K))?, temporal.detach());
        let (gain, _) = with_values(norm, "norm", gain_offset)?;
        let saved = self.saved_u.lock().ok().and_then(|mut u| u.take()).filter(|u| u.len() == z.elem_count());
        let u = match saved {
            Some(u) => Tensor::from_vec(u, (rows, K), z.device())?,
            None => z.matmul(&temporal)?,
        };
        let (d_u, d_norm) = with_values(&u, "z·T", |u| with_values(grad, "gradient", |g| Ok(backward(u, g, &gain))))?;
        let device = z.device();
        let d_u = Tensor::from_vec(d_u, (rows, K), device)?;
        let d_z = (grad.reshape((rows, K))? + d_u.matmul(&temporal.t()?)?)?.reshape(grad.shape())?;
        let d_t = z.t()?.matmul(&d_u)?;
        Ok((Some(d_z), Some(d_t), Some(Tensor::from_vec(d_norm, (2, F), device)?)))
    }
}

/// The LayerNorm's backward pass on raw values: `u`, `g` `[B][27][50]` → (`d_u` `[B][27][50]`,
/// `[d_alpha; d_beta]` `[2][27]`). With `x̂ = (u − mean)·s`: `d_beta[f] = Σ g`,
/// `d_alpha[f] = Σ g·x̂` (over samples and columns), and per column
/// `d_u = s · (g·alpha − mean_f(g·alpha) − x̂ · mean_f(g·alpha·x̂))`. The per-feature sums run
/// over `B·50` terms and are accumulated in f64.
fn backward(u: &[f32], g: &[f32], alpha: &[f32; F]) -> (Vec<f32>, Vec<f32>) {
    const N: f32 = F as f32;
    let mut d_u = vec![0.0f32; u.len()];
    let (mut d_alpha, mut d_beta) = ([0.0f64; F], [0.0f64; F]);
    for ((u, g), d_u) in u.chunks_exact(F * K).zip(g.chunks_exact(F * K)).zip(d_u.chunks_exact_mut(F * K)) {
        let (mean, inv_std) = statistics(u);
        // x_hat [27][50], ga = g·alpha [27][50]; column means of ga and ga·x_hat: [50].
        let mut x_hat = [[0.0f32; K]; F];
        let (mut mean_ga, mut mean_gax) = ([0.0f32; K], [0.0f32; K]);
        for f in 0..F {
            let (u_row, g_row) = (&u[f * K..(f + 1) * K], &g[f * K..(f + 1) * K]);
            let (mut sum_g, mut sum_gx) = (0.0f32, 0.0f32);
            for k in 0..K {
                let xh = (u_row[k] - mean[k]) * inv_std[k];
                x_hat[f][k] = xh;
                sum_g += g_row[k];
                sum_gx += g_row[k] * xh;
                let ga = g_row[k] * alpha[f];
                mean_ga[k] += ga;
                mean_gax[k] += ga * xh;
            }
            d_beta[f] += f64::from(sum_g);
            d_alpha[f] += f64::from(sum_gx);
        }
        for k in 0..K {
            mean_ga[k] /= N;
            mean_gax[k] /= N;
        }
        for f in 0..F {
            let (g_row, d_row) = (&g[f * K..(f + 1) * K], &mut d_u[f * K..(f + 1) * K]);
            for k in 0..K {
                d_row[k] = inv_std[k] * (g_row[k] * alpha[f] - mean_ga[k] - x_hat[f][k] * mean_gax[k]);
            }
        }
    }
    (d_u, d_alpha.iter().chain(&d_beta).map(|&v| v as f32).collect())
}
