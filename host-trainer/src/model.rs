//! The IntentMotion predictor and classifier as differentiable candle models, computing exactly
//! what `intentmotion_core` computes (a test checks the two agree within 1e-5 m).
//!
//! ```text
//! inputs        [B, 50, 27]   frames, oldest first
//! · fc_in       [B, 50, 27]   (B·50, 27) @ W_in (27, 27)   fc_in before the DCT: both are linear
//! transpose     [B, 27, 50]   feature-major: the layout of core's residual stream
//! · DCTᵀ        [B, 27, 50]   (B·27, 50) @ DCTᵀ (50, 50)   z[b][f][k]
//! + b_in (+ embedding[intention])  broadcast over k
//! 48 × z += LN_f(z · T_l)   one fused op each: (B·27, 50) @ T_l (50, 50), LayerNorm over f
//! transpose     [B, 50, 27]
//! · fc_out      [B, 50, 27]   coefficients (DCT domain)
//! predictor:  IDCT rows 0..H · coefficients + last input frame   → [B, H, 27]
//! classifier: mean of coefficient rows 0..10 → 27 → 128 → ReLU → 64 → ReLU → 2  → [B, 2]
//! ```
//! `H` is the predictor's [`Horizon`]: 10 frames (the paper's model, 25 by core's 3-step rollout)
//! or 25 (a one-shot model, whose 25-frame prediction is this one forward pass). The classifier's
//! own motion output is always 10 frames.
//!
//! The temporal layers are one `(B·27) × 50 @ 50 × 50` product each, on a contiguous tensor, so
//! neither direction of the 48 blocks needs a copy or a transpose. The temporal biases of the
//! reference model are omitted: LayerNorm over the features cancels them (see
//! `intentmotion_core::weights`). Matrices are input-major (`W[i][o]`, as in core), so a layer is
//! `x @ W` and converting to and from core's weight structs is a plain copy.

mod block;

pub use block::block;

use candle_core::{DType, Device, Result, Tensor, Var};
use intentmotion_core::dct::{DCT, IDCT_COLS, IDCT_COLS_ONE_SHOT};
use intentmotion_core::{
    Backbone as CoreBackbone, ClassifierWeights, FEATURES, FRAMES_IN, FRAMES_OUT, Horizon, Linear as CoreLinear,
    PredictorWeights,
};

/// A bias-ful linear layer `x @ W + b`.
#[derive(Clone, Debug)]
pub struct Linear {
    /// `[IN, OUT]`, input-major.
    pub weight: Var,
    /// `[OUT]`.
    pub bias: Var,
}

impl Linear {
    fn from_core<const IN: usize, const OUT: usize>(l: &CoreLinear<f32, IN, OUT>, dev: &Device) -> Result<Self> {
        Ok(Self {
            weight: Var::from_slice(l.matrix.weight.as_flattened(), (IN, OUT), dev)?,
            bias: Var::from_slice(&l.bias, OUT, dev)?,
        })
    }

    fn to_core<const IN: usize, const OUT: usize>(&self, l: &mut CoreLinear<f32, IN, OUT>) -> Result<()> {
        copy_into(&self.weight, l.matrix.weight.as_flattened_mut())?;
        copy_into(&self.bias, &mut l.bias)
    }

    /// `[R, IN] → [R, OUT]`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        x.matmul(self.weight.as_tensor())?.broadcast_add(self.bias.as_tensor())
    }

    fn vars(&self) -> [&Var; 2] {
        [&self.weight, &self.bias]
    }
}

/// One residual block's parameters.
#[derive(Clone, Debug)]
pub struct Block {
    /// `[50, 50]`, input-major.
    pub temporal: Var,
    /// LayerNorm gain (row 0) and offset (row 1): `[2, 27]`.
    pub norm: Var,
}

/// The siMLPe backbone.
#[derive(Clone, Debug)]
pub struct Backbone {
    /// 27 → 27 over the features.
    pub fc_in: Linear,
    /// The blocks (48 in the paper; core's `Backbone::depth`).
    pub blocks: Vec<Block>,
    /// 27 → 27 over the features.
    pub fc_out: Linear,
    /// `DCTᵀ` `[50, 50]`: `(B·27, 50) @ dct_t` transforms each feature's 50 frames.
    dct_t: Tensor,
    /// The frames [`Backbone::motion`] predicts.
    horizon: Horizon,
    /// The used IDCT rows `0..H`, transposed: `[50, H]` (core's `IDCT_COLS` or `IDCT_COLS_ONE_SHOT`).
    idct_t: Tensor,
}

/// Core's IDCT rows `0..H` of `horizon`, transposed, flat: `[50][H]`.
fn idct_cols(horizon: Horizon) -> &'static [f32] {
    match horizon {
        Horizon::Rollout => IDCT_COLS.as_flattened(),
        Horizon::OneShot => IDCT_COLS_ONE_SHOT.as_flattened(),
    }
}

impl Backbone {
    fn from_core(b: &CoreBackbone<f32>, horizon: Horizon, dev: &Device) -> Result<Self> {
        let blocks = b
            .used_blocks()
            .iter()
            .map(|block| {
                Ok(Block {
                    temporal: Var::from_slice(block.temporal.weight.as_flattened(), (FRAMES_IN, FRAMES_IN), dev)?,
                    norm: Var::from_slice(&[block.alpha, block.beta].concat(), (2, FEATURES), dev)?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let dct_t = Tensor::from_slice(DCT.as_flattened(), (FRAMES_IN, FRAMES_IN), dev)?.t()?.contiguous()?;
        let idct_t = Tensor::from_slice(idct_cols(horizon), (FRAMES_IN, horizon.frames()), dev)?;
        Ok(Self {
            fc_in: Linear::from_core(&b.fc_in, dev)?,
            blocks,
            fc_out: Linear::from_core(&b.fc_out, dev)?,
            dct_t,
            horizon,
            idct_t,
        })
    }

    /// The frames [`Backbone::motion`] predicts: `H = horizon().frames()`.
    pub fn horizon(&self) -> Horizon {
        self.horizon
    }

    fn to_core(&self, b: &mut CoreBackbone<f32>) -> Result<()> {
        self.fc_in.to_core(&mut b.fc_in)?;
        self.fc_out.to_core(&mut b.fc_out)?;
        b.depth = self.blocks.len();
        for (ours, theirs) in self.blocks.iter().zip(b.used_blocks_mut()) {
            copy_into(&ours.temporal, theirs.temporal.weight.as_flattened_mut())?;
            let mut norm = [[0.0f32; FEATURES]; 2];
            copy_into(&ours.norm, norm.as_flattened_mut())?;
            [theirs.alpha, theirs.beta] = norm;
        }
        Ok(())
    }

    fn vars(&self) -> Vec<&Var> {
        let mut vars = self.fc_in.vars().to_vec();
        for block in &self.blocks {
            vars.extend([&block.temporal, &block.norm]);
        }
        vars.extend(self.fc_out.vars());
        vars
    }

    /// `inputs` `[B, 50, 27]`, `offset` `[B, 27]` (embedding rows) or none → coefficients
    /// `[B, 50, 27]` (fc_out's output, DCT domain).
    pub fn forward(&self, inputs: &Tensor, offset: Option<&Tensor>) -> Result<Tensor> {
        let b = inputs.dim(0)?;
        // [B·50, 27] @ [27, 27] → [B, 50, 27] → [B, 27, 50] → (B·27, 50) @ DCTᵀ
        let x = inputs.reshape((b * FRAMES_IN, FEATURES))?.matmul(self.fc_in.weight.as_tensor())?;
        let x = x.reshape((b, FRAMES_IN, FEATURES))?.transpose(1, 2)?.contiguous()?;
        let z = x.reshape((b * FEATURES, FRAMES_IN))?.matmul(&self.dct_t)?.reshape((b, FEATURES, FRAMES_IN))?;
        // shift [B, 27] or [27] → [.., 27, 1], broadcast over the 50 coefficients
        let shift = match offset {
            Some(offset) => offset.broadcast_add(self.fc_in.bias.as_tensor())?.unsqueeze(2)?,
            None => self.fc_in.bias.as_tensor().unsqueeze(1)?,
        };
        let mut z = z.broadcast_add(&shift)?; // [B, 27, 50]
        for b in &self.blocks {
            z = block(&z, b.temporal.as_tensor(), b.norm.as_tensor())?; // [B, 27, 50]
        }
        // [B, 27, 50] → [B, 50, 27] → (B·50, 27) @ W_out + b_out
        let z = z.transpose(1, 2)?.contiguous()?.reshape((b * FRAMES_IN, FEATURES))?;
        self.fc_out.forward(&z)?.reshape((b, FRAMES_IN, FEATURES))
    }

    /// Coefficients `[B, 50, 27]` → `H` absolute frames `[B, H, 27]`: IDCT rows 0..H plus the
    /// last frame of `inputs` `[B, 50, 27]` (`H` = [`Backbone::horizon`]'s frames).
    pub fn motion(&self, coefficients: &Tensor, inputs: &Tensor) -> Result<Tensor> {
        let b = coefficients.dim(0)?;
        // [B, 27, 50] as (B·27, 50) @ [50, H] → [B, 27, H] → [B, H, 27]
        let c = coefficients.transpose(1, 2)?.contiguous()?.reshape((b * FEATURES, FRAMES_IN))?;
        let frames = c.matmul(&self.idct_t)?.reshape((b, FEATURES, self.horizon.frames()))?.transpose(1, 2)?;
        let last = inputs.narrow(1, FRAMES_IN - 1, 1)?; // [B, 1, 27]
        frames.broadcast_add(&last)
    }
}

/// The motion predictor (with the intention embedding, or without as siMLPe).
#[derive(Clone, Debug)]
pub struct Predictor {
    /// The backbone.
    pub backbone: Backbone,
    /// `[2, 27]`, present iff the predictor is conditioned on the intention.
    pub embedding: Option<Var>,
}

impl Predictor {
    /// Copies `weights`, with their horizon (an unconditioned predictor's embedding is dropped).
    ///
    /// # Errors
    /// candle's (none on the CPU in practice).
    pub fn from_weights(weights: &PredictorWeights<f32>, dev: &Device) -> Result<Self> {
        let embedding = match weights.conditioned {
            true => Some(Var::from_slice(weights.embedding.as_flattened(), (2, FEATURES), dev)?),
            false => None,
        };
        Ok(Self { backbone: Backbone::from_core(&weights.backbone, weights.horizon, dev)?, embedding })
    }

    /// The frames one forward pass predicts.
    pub fn horizon(&self) -> Horizon {
        self.backbone.horizon
    }

    /// The weights as core's struct.
    ///
    /// # Errors
    /// candle's.
    pub fn to_weights(&self) -> Result<Box<PredictorWeights<f32>>> {
        let mut w = Box::new(PredictorWeights::zeroed(self.embedding.is_some()));
        w.horizon = self.backbone.horizon;
        self.backbone.to_core(&mut w.backbone)?;
        if let Some(embedding) = &self.embedding {
            copy_into(embedding, w.embedding.as_flattened_mut())?;
        }
        Ok(w)
    }

    /// All trainable parameters, in a fixed order.
    pub fn vars(&self) -> Vec<&Var> {
        let mut vars = self.backbone.vars();
        vars.extend(&self.embedding);
        vars
    }

    /// `inputs` `[B, 50, 27]`, `intention` `[B]` u32 labels → `H` frames `[B, H, 27]`
    /// (`H` = [`Predictor::horizon`]'s frames: 10, or 25 for a one-shot model).
    ///
    /// # Errors
    /// Shape errors (a label ≥ 2 is an index error).
    pub fn forward(&self, inputs: &Tensor, intention: &Tensor) -> Result<Tensor> {
        let offset = match &self.embedding {
            Some(e) => Some(e.as_tensor().index_select(intention, 0)?), // [B, 27]
            None => None,
        };
        let coefficients = self.backbone.forward(inputs, offset.as_ref())?;
        self.backbone.motion(&coefficients, inputs)
    }
}

/// The intention classifier: backbone + head.
#[derive(Clone, Debug)]
pub struct Classifier {
    /// The backbone.
    pub backbone: Backbone,
    /// 27 → 128, 128 → 64, 64 → 2.
    pub head: [Linear; 3],
}

impl Classifier {
    /// Copies `weights`.
    ///
    /// # Errors
    /// candle's.
    pub fn from_weights(weights: &ClassifierWeights<f32>, dev: &Device) -> Result<Self> {
        let h = &weights.head;
        Ok(Self {
            backbone: Backbone::from_core(&weights.backbone, Horizon::Rollout, dev)?,
            head: [
                Linear::from_core(&h.hidden1, dev)?,
                Linear::from_core(&h.hidden2, dev)?,
                Linear::from_core(&h.logits, dev)?,
            ],
        })
    }

    /// The weights as core's struct.
    ///
    /// # Errors
    /// candle's.
    pub fn to_weights(&self) -> Result<Box<ClassifierWeights<f32>>> {
        let mut w = Box::new(ClassifierWeights::zeroed());
        self.backbone.to_core(&mut w.backbone)?;
        let [h1, h2, logits] = &self.head;
        h1.to_core(&mut w.head.hidden1)?;
        h2.to_core(&mut w.head.hidden2)?;
        logits.to_core(&mut w.head.logits)?;
        Ok(w)
    }

    /// All trainable parameters, in a fixed order.
    pub fn vars(&self) -> Vec<&Var> {
        let mut vars = self.backbone.vars();
        vars.extend(self.head.iter().flat_map(Linear::vars));
        vars
    }

    /// `inputs` `[B, 50, 27]` → (logits `[B, 2]`, the network's own 10 frames `[B, 10, 27]`).
    ///
    /// # Errors
    /// Shape errors.
    pub fn forward(&self, inputs: &Tensor) -> Result<(Tensor, Tensor)> {
        let coefficients = self.backbone.forward(inputs, None)?;
        let pooled = coefficients.narrow(1, 0, FRAMES_OUT)?.mean(1)?; // [B, 27]
        let [h1, h2, logits] = &self.head;
        let h = h1.forward(&pooled)?.relu()?; // [B, 128]
        let h = h2.forward(&h)?.relu()?; // [B, 64]
        let logits = logits.forward(&h)?; // [B, 2]
        Ok((logits, self.backbone.motion(&coefficients, inputs)?))
    }
}

/// Copies a parameter into a core weight slice of the same length.
fn copy_into(var: &Var, dst: &mut [f32]) -> Result<()> {
    let values = var.as_tensor().flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()?;
    if values.len() != dst.len() {
        return Err(candle_core::Error::Msg(format!("parameter has {} values, expected {}", values.len(), dst.len())));
    }
    dst.copy_from_slice(&values);
    Ok(())
}
