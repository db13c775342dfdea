//! Generative NeMF (§3.3, supplement §1.2): two convolutional encoders give
//! q(z_l | X) and q(z_g | r^o); an MLP decoder maps (PE(t), z_l) to local
//! joint rotations, and (its features, PE(t), z_l, z_g) to root orientation.
//!
//! Every decoder layer re-injects [PE(t), z] through a skip connection. Its
//! weight is split in three (hidden, PE(t), z) so the z product — constant
//! over t for one clip — is computed once per clip and broadcast over frames.

use candle_core::{D, Module, Result, Tensor};
use candle_nn::{Init, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use super::ops::LayerNorm;
use super::skelconv::{ConvResBlock, SkelResBlock, Topology};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    pub joints: usize,
    pub parents: Vec<Option<usize>>,
    /// Frames per training window (the time axis of the encoders).
    pub window: usize,
    pub z_local: usize,
    pub z_global: usize,
    /// Channels per joint after each skeleton residual block.
    pub enc_channels: Vec<usize>,
    /// Channels after each root-orientation residual block.
    pub root_channels: Vec<usize>,
    pub kernel: usize,
    pub width: usize,
    /// Decoder layers that see only [PE(t), z_l].
    pub local_layers: usize,
    /// Final layers that also see z_g and produce the root orientation.
    pub global_layers: usize,
    /// Positional-encoding frequencies L.
    pub pe_freqs: usize,
}

/// The named network sizes (`preset` in a training config,
/// `nemf bench train-step --preset`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// [`Config::cpu`].
    #[default]
    Cpu,
    /// [`Config::paper`].
    Paper,
}

impl Preset {
    pub fn config(self, joints: usize, parents: Vec<Option<usize>>) -> Config {
        match self {
            Preset::Cpu => Config::cpu(joints, parents),
            Preset::Paper => Config::paper(joints, parents),
        }
    }
}

impl Config {
    /// The paper's network: 1024 wide, 11 layers, z_l 1024, z_g 256.
    pub fn paper(joints: usize, parents: Vec<Option<usize>>) -> Self {
        Config {
            joints,
            parents,
            window: 128,
            z_local: 1024,
            z_global: 256,
            enc_channels: vec![32, 64, 128, 256],
            root_channels: vec![128, 256, 512, 512],
            kernel: 4,
            width: 1024,
            local_layers: 9,
            global_layers: 2,
            pe_freqs: 7,
        }
    }

    /// Sized so one epoch over the Bandai set fits in minutes on 2 CPU cores.
    pub fn cpu(joints: usize, parents: Vec<Option<usize>>) -> Self {
        Config {
            joints,
            parents,
            window: 128,
            z_local: 256,
            z_global: 64,
            enc_channels: vec![16, 32, 48, 64],
            root_channels: vec![32, 64, 128, 128],
            kernel: 4,
            width: 512,
            local_layers: 6,
            global_layers: 2,
            pe_freqs: 7,
        }
    }

    pub fn pe_dim(&self) -> usize {
        1 + 2 * self.pe_freqs
    }
    pub fn x_dim(&self) -> usize {
        self.joints * crate::motion::features::JOINT_FEATURES
    }
}

/// PE(t) = [t, sin(2^k π t), cos(2^k π t)] for k < L; t: (…, 1) → (…, 1 + 2L).
pub fn positional_encoding(t: &Tensor, freqs: usize) -> Result<Tensor> {
    let mut parts = vec![t.clone()];
    for k in 0..freqs {
        let s = (t * (std::f64::consts::PI * (1u64 << k) as f64))?;
        parts.push(s.sin()?);
        parts.push(s.cos()?);
    }
    Tensor::cat(&parts, D::Minus1)
}

/// Encoder of local motion X (B, T, J·15) → (μ, log σ²) of z_l.
pub struct LocalEncoder {
    blocks: Vec<SkelResBlock>,
    mu: Linear,
    logvar: Linear,
}

impl LocalEncoder {
    pub fn load(vb: VarBuilder, cfg: &Config) -> Result<Self> {
        Self::load_with(vb, cfg, crate::motion::features::JOINT_FEATURES)
    }

    /// The encoder over `per_joint` input channels a joint (the key encoder
    /// adds a key-mask channel to the 15 motion features).
    pub fn load_with(vb: VarBuilder, cfg: &Config, per_joint: usize) -> Result<Self> {
        let mut topo = Topology { parents: cfg.parents.clone() };
        let mut cin = per_joint;
        let mut blocks = Vec::new();
        let mut t = cfg.window;
        for (i, &c) in cfg.enc_channels.iter().enumerate() {
            let b = SkelResBlock::load(vb.pp(format!("block{i}")), &topo, cin, c, cfg.kernel, 2, true)?;
            topo = b.out_topology.clone();
            cin = c;
            t = t.div_ceil(2);
            blocks.push(b);
        }
        let flat = topo.len() * cin * t;
        let mu = candle_nn::linear(flat, cfg.z_local, vb.pp("mu"))?;
        let logvar = logvar_head(vb.pp("logvar"), flat, cfg.z_local)?;
        Ok(LocalEncoder { blocks, mu, logvar })
    }

    pub fn forward(&self, x: &Tensor) -> Result<(Tensor, Tensor)> {
        let mut h = x.clone();
        for b in &self.blocks {
            h = b.forward(&h)?;
        }
        let h = h.flatten_from(1)?;
        Ok((self.mu.forward(&h)?, clamp_logvar(self.logvar.forward(&h)?)?))
    }
}

/// The log-variance head starts near zero (σ ≈ 1): with the default init the
/// first batches drew σ up to e⁹ and the tiny KL weight could not pull it back.
fn logvar_head(vb: VarBuilder, i: usize, o: usize) -> Result<Linear> {
    let b = 0.01 / (i as f64).sqrt();
    let w = vb.get_with_hints((o, i), "weight", Init::Uniform { lo: -b, up: b })?;
    let bias = vb.get_with_hints(o, "bias", Init::Const(0.0))?;
    Ok(Linear::new(w, Some(bias)))
}

/// log σ² is kept in a range where exp() stays finite.
fn clamp_logvar(l: Tensor) -> Result<Tensor> {
    l.clamp(-12.0, 6.0)
}

/// Encoder of root orientation (B, T, 6) → (μ, log σ²) of z_g.
pub struct RootEncoder {
    blocks: Vec<ConvResBlock>,
    mu: Linear,
    logvar: Linear,
}

impl RootEncoder {
    pub fn load(vb: VarBuilder, cfg: &Config) -> Result<Self> {
        Self::load_with(vb, cfg, 6)
    }

    /// The encoder over `channels` input channels a frame.
    pub fn load_with(vb: VarBuilder, cfg: &Config, channels: usize) -> Result<Self> {
        let mut cin = channels;
        let mut t = cfg.window;
        let mut blocks = Vec::new();
        for (i, &c) in cfg.root_channels.iter().enumerate() {
            blocks.push(ConvResBlock::load(vb.pp(format!("block{i}")), cin, c, cfg.kernel, 2)?);
            cin = c;
            t = t.div_ceil(2);
        }
        let mu = candle_nn::linear(cin * t, cfg.z_global, vb.pp("mu"))?;
        let logvar = logvar_head(vb.pp("logvar"), cin * t, cfg.z_global)?;
        Ok(RootEncoder { blocks, mu, logvar })
    }

    pub fn forward(&self, r: &Tensor) -> Result<(Tensor, Tensor)> {
        let mut h = r.clone();
        for b in &self.blocks {
            h = b.forward(&h)?;
        }
        let h = h.flatten_from(1)?;
        Ok((self.mu.forward(&h)?, clamp_logvar(self.logvar.forward(&h)?)?))
    }
}

/// One skip-connected decoder layer: ReLU(LN(W_h h + W_pe PE(t) + W_z z + b)).
pub struct SkipLayer {
    wh: Option<Linear>,
    wpe: Linear,
    wz: Linear,
    ln: LayerNorm,
}

impl SkipLayer {
    /// (W_h, W_pe, W_z, LayerNorm), for the hand-written TTO decoder.
    pub(crate) fn parts(&self) -> (Option<&Linear>, &Linear, &Linear, &LayerNorm) {
        (self.wh.as_ref(), &self.wpe, &self.wz, &self.ln)
    }

    fn load(vb: VarBuilder, hidden: usize, pe: usize, z: usize, width: usize) -> Result<Self> {
        let lin = |vb: VarBuilder, i: usize, bias: bool| -> Result<Linear> {
            let bound = (3.0 / (hidden + pe + z) as f64).sqrt();
            let w = vb.get_with_hints((width, i), "weight", Init::Uniform { lo: -bound, up: bound })?;
            let b = if bias { Some(vb.get_with_hints(width, "bias", Init::Const(0.0))?) } else { None };
            Ok(Linear::new(w, b))
        };
        Ok(SkipLayer {
            wh: if hidden > 0 { Some(lin(vb.pp("wh"), hidden, false)?) } else { None },
            wpe: lin(vb.pp("wpe"), pe, false)?,
            wz: lin(vb.pp("wz"), z, true)?,
            ln: LayerNorm::load(vb.pp("ln"), width)?,
        })
    }

    /// The per-clip part, (B, 1, W).
    fn z_term(&self, z: &Tensor) -> Result<Tensor> {
        self.wz.forward(z)?.unsqueeze(1)
    }

    /// The same layer without autograd, elementwise work fused.
    fn forward_inference(&self, h: Option<&Tensor>, pe: &Tensor, zt: &Tensor) -> Result<Tensor> {
        let mut a = self.wpe.forward(pe)?;
        if let (Some(wh), Some(h)) = (&self.wh, h) {
            a = (a + wh.forward(h)?)?;
        }
        self.ln.add_norm_relu(&a, zt)
    }

    /// `h`: (B, S, hidden) or None; `pe`: (B, S, pe); `zt`: (B, 1, W).
    fn forward(&self, h: Option<&Tensor>, pe: &Tensor, zt: &Tensor) -> Result<Tensor> {
        let mut a = self.wpe.forward(pe)?;
        if let (Some(wh), Some(h)) = (&self.wh, h) {
            a = (a + wh.forward(h)?)?;
        }
        self.ln.forward(&a.broadcast_add(zt)?)?.relu()
    }
}

/// Decoder output for S time samples of B clips.
pub struct Decoded {
    /// (B, S, J, 6) local joint rotations (6D).
    pub local: Tensor,
    /// (B, S, 6) root orientation (6D).
    pub orient: Tensor,
}

/// The per-clip z terms of every layer, computed once and reused for any t.
pub struct ZTerms {
    local: Vec<Tensor>,
    global: Vec<Tensor>,
}

pub struct Decoder {
    local: Vec<SkipLayer>,
    local_out: Linear,
    global: Vec<SkipLayer>,
    global_out: Linear,
    identity_local: Tensor,
    identity_orient: Tensor,
    cfg: Config,
}

impl Decoder {
    pub(crate) fn parts(&self) -> (&[SkipLayer], &Linear, &[SkipLayer], &Linear, &Config) {
        (&self.local, &self.local_out, &self.global, &self.global_out, &self.cfg)
    }

    pub fn load(vb: VarBuilder, cfg: &Config) -> Result<Self> {
        let (w, pe) = (cfg.width, cfg.pe_dim());
        let mut local = Vec::new();
        for i in 0..cfg.local_layers {
            let hidden = if i == 0 { 0 } else { w };
            local.push(SkipLayer::load(vb.pp(format!("local{i}")), hidden, pe, cfg.z_local, w)?);
        }
        let small = |vb: VarBuilder, i: usize, o: usize| -> Result<Linear> {
            let b = 0.01 / (i as f64).sqrt();
            let wt = vb.get_with_hints((o, i), "weight", Init::Uniform { lo: -b, up: b })?;
            let bias = vb.get_with_hints(o, "bias", Init::Const(0.0))?;
            Ok(Linear::new(wt, Some(bias)))
        };
        let local_out = small(vb.pp("local_out"), w, cfg.joints * 6)?;
        let mut global = Vec::new();
        for i in 0..cfg.global_layers {
            global.push(SkipLayer::load(vb.pp(format!("global{i}")), w, pe, cfg.z_local + cfg.z_global, w)?);
        }
        let global_out = small(vb.pp("global_out"), w, 6)?;
        let id = [1f32, 0.0, 0.0, 0.0, 1.0, 0.0];
        let identity_local = Tensor::from_vec(id.repeat(cfg.joints), cfg.joints * 6, vb.device())?;
        let identity_orient = Tensor::from_vec(id.to_vec(), 6, vb.device())?;
        Ok(Decoder { local, local_out, global, global_out, identity_local, identity_orient, cfg: cfg.clone() })
    }

    /// Hoists the z products out of the per-frame work.
    pub fn z_terms(&self, z_l: &Tensor, z_g: &Tensor) -> Result<ZTerms> {
        let zlg = Tensor::cat(&[z_l, z_g], D::Minus1)?;
        Ok(ZTerms {
            local: self.local.iter().map(|l| l.z_term(z_l)).collect::<Result<_>>()?,
            global: self.global.iter().map(|l| l.z_term(&zlg)).collect::<Result<_>>()?,
        })
    }

    /// `t`: (B, S, 1) normalised times (frame / (window − 1) at 30 fps).
    pub fn forward(&self, t: &Tensor, zt: &ZTerms) -> Result<Decoded> {
        self.run(t, zt, false)
    }

    /// Forward for display and export: no autograd graph, fused layers.
    pub fn forward_inference(&self, t: &Tensor, zt: &ZTerms) -> Result<Decoded> {
        self.run(&t.detach(), zt, true)
    }

    fn run(&self, t: &Tensor, zt: &ZTerms, fast: bool) -> Result<Decoded> {
        let (b, s, _) = t.dims3()?;
        let pe = positional_encoding(t, self.cfg.pe_freqs)?;
        let layer = |l: &SkipLayer, h: Option<&Tensor>, z: &Tensor| if fast { l.forward_inference(h, &pe, &z.detach()) } else { l.forward(h, &pe, z) };
        let mut h: Option<Tensor> = None;
        for (l, z) in self.local.iter().zip(&zt.local) {
            h = Some(layer(l, h.as_ref(), z)?);
        }
        let h = h.expect("at least one local layer");
        let local = self.local_out.forward(&h)?.broadcast_add(&self.identity_local)?;
        let mut g = h;
        for (l, z) in self.global.iter().zip(&zt.global) {
            g = layer(l, Some(&g), z)?;
        }
        let orient = self.global_out.forward(&g)?.broadcast_add(&self.identity_orient)?;
        Ok(Decoded { local: local.reshape((b, s, self.cfg.joints, 6))?, orient })
    }
}

/// The whole generative model.
pub struct Nemf {
    pub local_enc: LocalEncoder,
    pub root_enc: RootEncoder,
    pub decoder: Decoder,
    pub cfg: Config,
}

impl Nemf {
    pub fn load(vb: VarBuilder, cfg: &Config) -> Result<Self> {
        Ok(Nemf {
            local_enc: LocalEncoder::load(vb.pp("enc_local"), cfg)?,
            root_enc: RootEncoder::load(vb.pp("enc_root"), cfg)?,
            decoder: Decoder::load(vb.pp("dec"), cfg)?,
            cfg: cfg.clone(),
        })
    }

    /// Posterior parameters: (μ_l, logσ²_l, μ_g, logσ²_g).
    pub fn encode(&self, x: &Tensor, root6d: &Tensor) -> Result<(Tensor, Tensor, Tensor, Tensor)> {
        let (ml, ll) = self.local_enc.forward(x)?;
        let (mg, lg) = self.root_enc.forward(root6d)?;
        Ok((ml, ll, mg, lg))
    }

    pub fn decode(&self, t: &Tensor, z_l: &Tensor, z_g: &Tensor) -> Result<Decoded> {
        let zt = self.decoder.z_terms(z_l, z_g)?;
        self.decoder.forward(t, &zt)
    }

    /// [`Nemf::decode`] for display: no gradients, fused layers.
    pub fn decode_inference(&self, t: &Tensor, z_l: &Tensor, z_g: &Tensor) -> Result<Decoded> {
        let zt = self.decoder.z_terms(&z_l.detach(), &z_g.detach())?;
        self.decoder.forward_inference(t, &zt)
    }
}

/// KL(N(μ, σ²) ‖ N(0, I)), averaged over the batch, summed over dimensions.
pub fn kl(mu: &Tensor, logvar: &Tensor) -> Result<Tensor> {
    let b = mu.dim(0)? as f64;
    let term = ((logvar.exp()? + mu.sqr()?)? - logvar)? - 1.0;
    term?.sum_all()? * (0.5 / b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn fused_inference_matches_autograd_path() {
        let parents = vec![None, Some(0), Some(1), Some(1)];
        let mut cfg = Config::cpu(4, parents);
        cfg.width = 64;
        cfg.z_local = 16;
        cfg.z_global = 8;
        let vm = candle_nn::VarMap::new();
        let dec = Decoder::load(crate::model::init::seeded(&vm, 3), &cfg).unwrap();
        let zl = Tensor::randn(0f32, 1.0, (2, 16), &Device::Cpu).unwrap();
        let zg = Tensor::randn(0f32, 1.0, (2, 8), &Device::Cpu).unwrap();
        let t = Tensor::rand(0f32, 1.0, (2, 37, 1), &Device::Cpu).unwrap();
        let zt = dec.z_terms(&zl, &zg).unwrap();
        let (a, b) = (dec.forward(&t, &zt).unwrap(), dec.forward_inference(&t, &zt).unwrap());
        for (x, y) in [(&a.local, &b.local), (&a.orient, &b.orient)] {
            let d = (x - y).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(d < 1e-4, "{d}");
        }
    }

    #[test]
    fn positional_encoding_layout() {
        let t = Tensor::new(&[[[0.25f32]]], &Device::Cpu).unwrap();
        let pe: Vec<f32> = positional_encoding(&t, 2).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        let p = std::f32::consts::PI;
        let want = [0.25, (p * 0.25).sin(), (p * 0.25).cos(), (2.0 * p * 0.25).sin(), (2.0 * p * 0.25).cos()];
        for (a, b) in pe.iter().zip(want) {
            assert!((a - b).abs() < 1e-6);
        }
    }
}
