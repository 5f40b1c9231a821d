//! Training (spec section 3): the pose loss, Adam with weight decay, training-mode BatchNorm,
//! dropout, horizontal-flip augmentation, over batches from a [`DataSource`].
//!
//! Stage 1 trains the visual encoder, inertial encoder and fused decoder on `y_f`; stage 2
//! trains the inertial decoder alone on `y_i`, over the frozen inertial encoder (eval mode).
//! A [`Trainer`] checkpoints model and optimizer to safetensors and resumes from them.

use crate::net::{pose_loss, ALPHA, IMU_CH, IMU_LEN};
use crate::weights::{read_safetensors, write_safetensors, Checkpoint, StoreAs, Value};
use crate::{ForwardOpts, ModelError, UlVio};
use autograd_lite::optim::AdamState;
use autograd_lite::{Adam, BnMode};
use std::path::{Path, PathBuf};
use tensor::dropout::SplitMix64;
use tensor::{Shape, Tensor};

pub use vio_data::{
    check_sample_buffers, DataSource, InMemorySource, SampleError, SourceError, IMU_VALUES,
    POSE_VALUES,
};

/// Mirrors a sample left to right: both frames' columns, and the IMU and pose components that
/// change sign under the mirror (IMU ay, wx, wz; pose ry, rz, tx).
pub fn hflip(pair: &mut [f32], w: usize, imu: &mut [f32], target: &mut [f32]) {
    for row in pair.chunks_exact_mut(w) {
        row.reverse();
    }
    for s in imu.chunks_exact_mut(IMU_CH) {
        for c in [1, 3, 5] {
            s[c] = -s[c];
        }
    }
    for c in [1, 2, 3] {
        target[c] = -target[c];
    }
}

/// Which parameters a run trains.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Visual encoder, inertial encoder and fused decoder, on `y_f`.
    One,
    /// The inertial decoder alone, on `y_i`, over the frozen inertial encoder.
    Two,
}

/// Settings of a training run; [`TrainConfig::stage1`] and [`TrainConfig::stage2`] give the
/// spec's.
#[derive(Clone, Debug)]
pub struct TrainConfig {
    /// Which parameters are trained, on which pose.
    pub stage: Stage,
    /// Epochs to train in all; a resumed trainer runs only those not yet done.
    pub epochs: usize,
    /// Samples per batch (must be positive); an epoch's last batch may be smaller, and is
    /// skipped if it holds a single sample (unless the set has only one).
    pub batch: usize,
    /// Learning rate from epoch 0 (until a step in `lr_steps` replaces it).
    pub lr: f32,
    /// `(epoch, rate)` steps: from that epoch (counting from 0) on, the learning rate is
    /// `rate`; the latest step at or before the epoch wins.
    pub lr_steps: Vec<(usize, f32)>,
    /// Adam's L2 penalty: `weight_decay * p` added to each gradient (not decoupled).
    pub weight_decay: f32,
    /// Weight of the rotation error against the translation error in the loss (spec: 100).
    pub alpha: f32,
    /// **\[ours\]** Stage 1 only: also train the inertial decoder on `y_i`, adding this weight
    /// times its loss, so that the inertial encoder learns what an inertial-only pose needs
    /// (over the encoder stage 1 trains for the fused pose alone, a stage-2 decoder cannot
    /// tell speed: see training/README). 0 (the spec's stage 1) leaves `D_i` out.
    pub inertial_weight: f32,
    /// Dropout (p = 0.2) in the decoders during training.
    pub dropout: bool,
    /// Mirror each sample left to right with probability 0.5 ([`hflip`]).
    pub flip: bool,
    /// Seed of the sample order, the flips and the dropout masks: a run is reproducible.
    pub seed: u64,
    /// Where to write `model.safetensors` and `trainer.safetensors` after each epoch.
    pub checkpoint_dir: Option<PathBuf>,
    /// Stop after this many steps in all (tests and smoke runs).
    pub max_steps: Option<usize>,
}

/// Where an epoch is, for a progress display ([`Trainer::on_step`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepProgress {
    /// The epoch (counting from 0).
    pub epoch: usize,
    /// Batches done in this epoch.
    pub done: usize,
    /// Batches in this epoch.
    pub batches: usize,
    /// The loss of the batch just done.
    pub loss: f32,
}

impl TrainConfig {
    /// Stage 1: Adam lr 1e-4, weight decay 5e-6, batch 16, alpha 100, dropout, flips.
    pub fn stage1(epochs: usize) -> Self {
        TrainConfig {
            stage: Stage::One,
            epochs,
            batch: 16,
            lr: 1e-4,
            lr_steps: vec![],
            weight_decay: 5e-6,
            alpha: ALPHA,
            inertial_weight: 0.0,
            dropout: true,
            flip: true,
            seed: 0,
            checkpoint_dir: None,
            max_steps: None,
        }
    }

    /// Stage 2: the same with batch 64.
    pub fn stage2(epochs: usize) -> Self {
        TrainConfig {
            stage: Stage::Two,
            batch: 64,
            ..Self::stage1(epochs)
        }
    }

    fn lr_at(&self, epoch: usize) -> f32 {
        self.lr_steps
            .iter()
            .filter(|(e, _)| *e <= epoch)
            .max_by_key(|(e, _)| *e)
            .map_or(self.lr, |(_, r)| *r)
    }
}

/// What one epoch did.
#[derive(Clone, Debug, PartialEq)]
pub struct EpochLog {
    /// The epoch (counting from 0).
    pub epoch: usize,
    /// Steps (batches) taken since the run began, this epoch included.
    pub steps: usize,
    /// The mean of this epoch's batch losses.
    pub mean_loss: f32,
    /// The learning rate this epoch used.
    pub lr: f32,
    /// Validation translation RMSE (m) and rotation RMSE (degrees), when a set was given.
    pub val: Option<(f32, f32)>,
    /// Each validation sample's `[predicted, target]` pose (`[rx, ry, rz, tx, ty, tz]`), in
    /// the set's order: for metrics over whole drives (t_rel), which need the data's layout.
    pub val_poses: Vec<[[f32; 6]; 2]>,
}

impl std::fmt::Display for EpochLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "epoch {:>3}  steps {:>6}  lr {:.1e}  loss {:.5}",
            self.epoch, self.steps, self.lr, self.mean_loss
        )?;
        if let Some((t, r)) = self.val {
            write!(f, "  val t_rmse {t:.4} m  r_rmse {r:.4} deg")?;
        }
        Ok(())
    }
}

/// Runs training: owns the optimizer, the sample order and the batch buffers.
pub struct Trainer {
    /// The run's settings.
    pub cfg: TrainConfig,
    /// The optimizer and its moments, one per parameter (saved in `trainer.safetensors`).
    pub opt: Adam,
    /// Epochs finished so far (restored on resume).
    pub epoch: usize,
    /// Steps (batches) taken so far, over all epochs (restored on resume).
    pub step: usize,
    pair: Vec<f32>,
    imu: Vec<f32>,
    target: Vec<f32>,
    on_step: Option<StepHook>,
}

/// What [`Trainer::on_step`] keeps.
type StepHook = Box<dyn FnMut(&StepProgress) + Send>;

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("cfg", &self.cfg)
            .field("epoch", &self.epoch)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

impl Trainer {
    /// A trainer for `model`, whose `requires_grad` flags it sets for the stage.
    pub fn new(cfg: TrainConfig, model: &mut UlVio) -> Result<Self, ModelError> {
        if cfg.batch == 0 {
            return Err(ModelError::Arg("batch size must be positive".into()));
        }
        if cfg.stage == Stage::Two && model.inertial_decoder.is_none() {
            return Err(ModelError::Arg(
                "stage 2 trains the inertial decoder, and this model has none".into(),
            ));
        }
        if cfg.inertial_weight > 0.0
            && (cfg.stage == Stage::Two || model.inertial_decoder.is_none())
        {
            return Err(ModelError::Arg(
                "an inertial loss weight is for stage 1 of a model with an inertial decoder".into(),
            ));
        }
        // Stage 1: everything but D_i (and D_i too with the joint inertial loss); stage 2: D_i.
        let (stage, joint) = (cfg.stage, cfg.inertial_weight > 0.0);
        let trains = move |n: &str| match stage {
            Stage::One => joint || !n.starts_with("inertial_decoder."),
            Stage::Two => n.starts_with("inertial_decoder."),
        };
        model.params_mut().set_requires_grad_where(true, trains);
        model
            .params_mut()
            .set_requires_grad_where(false, move |n| !trains(n));
        let opt = Adam::new(cfg.lr, cfg.weight_decay);
        Ok(Trainer {
            cfg,
            opt,
            epoch: 0,
            step: 0,
            pair: vec![],
            imu: vec![],
            target: vec![],
            on_step: None,
        })
    }

    /// Calls `f` after every batch (for a progress bar: the library draws nothing itself).
    pub fn on_step(&mut self, f: impl FnMut(&StepProgress) + Send + 'static) {
        self.on_step = Some(Box::new(f));
    }

    /// One optimisation step on samples `idx` of `data`; returns the batch loss.
    pub fn step_on(
        &mut self,
        model: &mut UlVio,
        data: &mut dyn DataSource,
        idx: &[usize],
    ) -> Result<f32, ModelError> {
        let (h, w) = data.frame_size();
        let n = idx.len();
        let frames = self.cfg.stage == Stage::One;
        let px = if frames { 6 * h * w } else { 0 };
        self.pair.resize(n * px, 0.0);
        self.imu.resize(n * IMU_VALUES, 0.0);
        self.target.resize(n * POSE_VALUES, 0.0);
        let mut rng =
            SplitMix64(self.cfg.seed ^ (self.step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        for (j, &i) in idx.iter().enumerate() {
            let (p, u, t) = (
                &mut self.pair[j * px..][..px],
                &mut self.imu[j * IMU_VALUES..][..IMU_VALUES],
                &mut self.target[j * POSE_VALUES..][..POSE_VALUES],
            );
            if frames {
                data.fill(i, p, u, t).map_err(ModelError::Data)?;
            } else {
                data.fill_motion(i, u, t).map_err(ModelError::Data)?;
            }
            if self.cfg.flip && rng.uniform() < 0.5 {
                hflip(p, w, u, t);
            }
        }
        let loss = tensor::flushed(|| self.optimise(model, n, (h, w), &mut rng))?;
        self.step += 1;
        Ok(loss)
    }

    /// The forward, backward and Adam step on the filled batch of `n` samples.
    fn optimise(
        &mut self,
        model: &mut UlVio,
        n: usize,
        (h, w): (usize, usize),
        rng: &mut SplitMix64,
    ) -> Result<f32, ModelError> {
        let g = &mut model.graph;
        g.reset();
        let (pair, imu, target) = (&self.pair, &self.imu, &self.target);
        let imu_v = g.input_with(Shape::from([n, IMU_LEN, IMU_CH]), false, |d| {
            d.copy_from_slice(imu)
        })?;
        let tgt = g.input_with(Shape::from([n, POSE_VALUES]), false, |d| {
            d.copy_from_slice(target)
        })?;
        let seed = self.cfg.dropout.then(|| rng.next_u64());
        let (pred, inertial) = match self.cfg.stage {
            Stage::One => {
                let pair_v = g.input_with(Shape::from([n, 6, h, w]), false, |d| {
                    d.copy_from_slice(pair)
                })?;
                let out = model.forward(pair_v, imu_v, ForwardOpts::train(seed))?;
                let joint = self.cfg.inertial_weight > 0.0;
                (out.pose_fused, out.pose_inertial.filter(|_| joint))
            }
            Stage::Two => {
                let f = model.inertial_feature(imu_v, BnMode::Eval)?;
                let dec = model.inertial_decoder.expect("checked in new");
                (model.decode(dec, f, seed)?, None)
            }
        };
        let mut loss = pose_loss(&mut model.graph, pred, tgt, self.cfg.alpha)?;
        if let Some(yi) = inertial {
            let li = pose_loss(&mut model.graph, yi, tgt, self.cfg.alpha)?;
            let li = model.graph.scale(li, self.cfg.inertial_weight)?;
            loss = model.graph.add(loss, li)?;
        }
        model.graph.params.zero_grad();
        model.graph.backward(loss)?;
        self.opt.lr = self.cfg.lr_at(self.epoch);
        self.opt.step(&mut model.graph.params);
        Ok(model.graph.value(loss).data()[0])
    }

    /// One pass over `train` in a seeded random order, then validation on `val` if given and a
    /// checkpoint if configured. Stops early at `max_steps`.
    pub fn epoch(
        &mut self,
        model: &mut UlVio,
        train: &mut dyn DataSource,
        val: Option<&mut dyn DataSource>,
    ) -> Result<EpochLog, ModelError> {
        let mut order: Vec<usize> = (0..train.len()).collect();
        let mut rng = SplitMix64(self.cfg.seed.wrapping_add(self.epoch as u64 + 1));
        for k in (1..order.len()).rev() {
            order.swap(k, (rng.next_u64() % (k as u64 + 1)) as usize);
        }
        let batches: Vec<&[usize]> = order
            .chunks(self.cfg.batch)
            .filter(|b| b.len() > 1 || order.len() == 1)
            .collect();
        let (mut sum, mut count) = (0.0f64, 0);
        let total = batches.len();
        for b in batches {
            if self.cfg.max_steps.is_some_and(|m| self.step >= m) {
                break;
            }
            let l = self.step_on(model, train, b)?;
            sum += l as f64;
            count += 1;
            if let Some(f) = &mut self.on_step {
                f(&StepProgress {
                    epoch: self.epoch,
                    done: count,
                    batches: total,
                    loss: l,
                });
            }
        }
        let val_poses = match val {
            Some(v) => evaluate_poses(model, v, self.cfg.stage)?,
            None => Vec::new(),
        };
        let log = EpochLog {
            epoch: self.epoch,
            steps: self.step,
            mean_loss: (sum / count.max(1) as f64) as f32,
            lr: self.cfg.lr_at(self.epoch),
            val: (!val_poses.is_empty()).then(|| rmse(&val_poses)),
            val_poses,
        };
        self.epoch += 1;
        if let Some(dir) = self.cfg.checkpoint_dir.clone() {
            self.save(model, &dir)?;
        }
        Ok(log)
    }

    /// Trains for the configured epochs (from where a resumed trainer left off), calling
    /// `log` after each.
    pub fn fit(
        &mut self,
        model: &mut UlVio,
        train: &mut dyn DataSource,
        mut val: Option<&mut dyn DataSource>,
        mut log: impl FnMut(&EpochLog),
    ) -> Result<(), ModelError> {
        while self.epoch < self.cfg.epochs && self.cfg.max_steps.is_none_or(|m| self.step < m) {
            let v: Option<&mut dyn DataSource> = match val {
                Some(ref mut v) => Some(&mut **v),
                None => None,
            };
            let l = self.epoch(model, train, v)?;
            log(&l);
        }
        Ok(())
    }

    /// Writes `model.safetensors` and `trainer.safetensors` (Adam moments, epoch, step) in `dir`.
    pub fn save(&self, model: &UlVio, dir: &Path) -> Result<(), ModelError> {
        std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
        write_safetensors(
            &model.to_checkpoint(),
            StoreAs::F32,
            &dir.join("model.safetensors"),
        )?;
        let mut ck = Checkpoint::default();
        for ((_, p), st) in model.params().iter().zip(self.opt.state()) {
            if st.t == 0 {
                continue;
            }
            let t = |v: &[f32]| {
                Value::F32(
                    Tensor::from_vec(p.value.shape(), v.to_vec())
                        .expect("moment has the parameter's shape"),
                )
            };
            ck.tensors.push((format!("m.{}", p.name), t(&st.m)));
            ck.tensors.push((format!("v.{}", p.name), t(&st.v)));
            ck.tensors.push((
                format!("t.{}", p.name),
                Value::I64 {
                    shape: vec![],
                    data: vec![st.t as i64],
                },
            ));
        }
        ck.metadata.insert("epoch".into(), self.epoch.to_string());
        ck.metadata.insert("step".into(), self.step.to_string());
        write_safetensors(&ck, StoreAs::F32, &dir.join("trainer.safetensors"))
    }

    /// Restores the model's values and this trainer's optimizer, epoch and step from `dir`.
    pub fn resume(&mut self, model: &mut UlVio, dir: &Path) -> Result<(), ModelError> {
        let (loaded, _) = UlVio::from_checkpoint(
            &read_safetensors(&dir.join("model.safetensors"))?,
            crate::InertialDecoderPolicy::Absent,
        )?;
        for (id, p) in loaded.params().iter() {
            let dst = model
                .params_mut()
                .id(&p.name)
                .ok_or_else(|| ModelError::Unexpected(p.name.clone()))?;
            model.params_mut().get_mut(dst).value.copy_from(&p.value);
            let _ = id;
        }
        model.bn_counters = loaded.bn_counters;
        let path = dir.join("trainer.safetensors");
        let ck = read_safetensors(&path)?;
        let meta = |k: &str| -> Result<usize, ModelError> {
            ck.metadata
                .get(k)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| ModelError::Format {
                    path: path.clone(),
                    msg: format!("metadata `{k}` missing"),
                })
        };
        self.epoch = meta("epoch")?;
        self.step = meta("step")?;
        let mut state = vec![AdamState::default(); model.params().len()];
        for (id, p) in model.params().iter() {
            if let (Some(Value::F32(m)), Some(Value::F32(v)), Some(Value::I64 { data, .. })) = (
                ck.get(&format!("m.{}", p.name)),
                ck.get(&format!("v.{}", p.name)),
                ck.get(&format!("t.{}", p.name)),
            ) {
                state[id.0] = AdamState {
                    m: m.data().to_vec(),
                    v: v.data().to_vec(),
                    t: data.first().copied().unwrap_or(0) as u64,
                };
            }
        }
        self.opt.set_state(state);
        Ok(())
    }
}

/// Translation RMSE (m) and rotation RMSE (degrees) of the model's eval-mode poses over every
/// sample of `data` (`y_f` for stage 1, `y_i` for stage 2), one sample at a time.
pub fn evaluate(
    model: &mut UlVio,
    data: &mut dyn DataSource,
    stage: Stage,
) -> Result<(f32, f32), ModelError> {
    Ok(rmse(&evaluate_poses(model, data, stage)?))
}

/// The model's eval-mode pose and the target, `[predicted, target]`, for every sample of
/// `data` in order (`y_f` for stage 1, `y_i` for stage 2).
pub fn evaluate_poses(
    model: &mut UlVio,
    data: &mut dyn DataSource,
    stage: Stage,
) -> Result<Vec<[[f32; 6]; 2]>, ModelError> {
    evaluate_poses_with(model, data, stage, &mut || {})
}

/// [`evaluate_poses`], calling `tick` after each sample (a progress bar).
pub fn evaluate_poses_with(
    model: &UlVio,
    data: &mut dyn DataSource,
    stage: Stage,
    tick: &mut dyn FnMut(),
) -> Result<Vec<[[f32; 6]; 2]>, ModelError> {
    let (h, w) = data.frame_size();
    let (mut pair, mut imu, mut target) = (
        vec![0.0; 6 * h * w],
        vec![0.0; IMU_VALUES],
        vec![0.0; POSE_VALUES],
    );
    let mut session = crate::infer::Session::new();
    let mut out = Vec::with_capacity(data.len());
    for i in 0..data.len() {
        data.fill(i, &mut pair, &mut imu, &mut target)
            .map_err(ModelError::Data)?;
        let poses = session.run(model, &pair, Shape::from([1, 6, h, w]), &imu)?;
        let y = match stage {
            Stage::One => poses.fused,
            Stage::Two => poses
                .inertial
                .ok_or_else(|| ModelError::Arg("no inertial decoder".into()))?,
        };
        let mut pt = [[0.0; 6]; 2];
        pt[0].copy_from_slice(&y[..6]);
        pt[1].copy_from_slice(&target[..6]);
        out.push(pt);
        tick();
    }
    Ok(out)
}

/// Translation RMSE (m) and rotation RMSE (degrees) of `[predicted, target]` poses.
fn rmse(poses: &[[[f32; 6]; 2]]) -> (f32, f32) {
    let sq = |c: std::ops::Range<usize>| {
        poses
            .iter()
            .map(|[y, t]| {
                c.clone()
                    .map(|i| ((y[i] - t[i]) as f64).powi(2))
                    .sum::<f64>()
            })
            .sum::<f64>()
    };
    let n = poses.len().max(1) as f64;
    (
        (sq(3..6) / n).sqrt() as f32,
        (sq(0..3) / n).sqrt().to_degrees() as f32,
    )
}
