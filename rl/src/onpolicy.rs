//! The on-policy training workflow of `rl train --algo ppo|trpo` (OpenAI Spinning Up's loop over
//! K vectorised envs): epochs of `steps_per_epoch` fresh env steps (steps_per_epoch / K per env)
//! from the diagonal Gaussian policy ([`crate::gaussian`]), GAE-lambda advantages and
//! rewards-to-go, one policy update per epoch ([`crate::algo::ppo`], [`crate::algo::trpo`]) and
//! the value regression; around it the same workflow as the off-policy [`crate::train::Trainer`]:
//! deterministic evaluation on separate envs, `metrics.csv`, `policy.safetensors` /
//! `best.safetensors` (`squash = "clip"`), checkpoints (at epoch boundaries) and Ctrl-C.
//!
//! Paths and bootstrapping: an episode that terminates gets a final value 0; one cut by the time
//! limit (truncation) or by the epoch's end gets V of its last observation; a transition of an
//! exploded simulation (`info.unstable`) is dropped and its path cut at the observation it
//! started from (counted in `dropped_unstable`). `steps` is rounded up to whole epochs.

use crate::algo::ppo::Ppo;
use crate::algo::trpo::Trpo;
use crate::algo::UpdateStats;
use crate::checkpoint::{Checkpointed, TensorStore};
use crate::config::{is_on_policy, TrainConfig};
use crate::export::ExportedPolicy;
use crate::gaussian::{DiagGaussian, GaussianWorkspace};
use crate::nn::{Activation, Adam, AdamConfig, GemmConfig, GradMode, Mlp, MlpWorkspace};
use crate::train::{learner_threads, RunOptions, RunSummary};
use anyhow::{bail, Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::VecEnv;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Format tag of an on-policy run's `checkpoint/state.json`.
pub const ONPOLICY_CHECKPOINT_FORMAT: &str = "rl-onpolicy-checkpoint/1";

/// The state-value baseline V_phi(s) of both algorithms (Spinning Up's `MLPCritic`), fitted by
/// full-batch Adam steps on the mean squared error to the rewards-to-go.
pub struct ValueFunction {
    pub net: Mlp,
    pub opt: Adam,
    ws: MlpWorkspace,
    d_out: Vec<f32>,
}

impl ValueFunction {
    pub fn new(obs_dim: usize, hidden: &[usize], lr: f32, max_rows: usize, threads: usize, rng: &mut impl Rng) -> Self {
        let mut sizes = vec![obs_dim];
        sizes.extend_from_slice(hidden);
        sizes.push(1);
        let net = Mlp::new(&sizes, Activation::Relu, Activation::Identity, rng);
        ValueFunction {
            opt: Adam::new(net.n_params(), AdamConfig::with_lr(lr)),
            ws: MlpWorkspace::new(&net, max_rows).with_gemm(GemmConfig::with_threads(threads.max(1))),
            d_out: vec![0.0; max_rows],
            net,
        }
    }

    /// V(obs) into `out` (one value per row), in passes of at most the workspace's rows.
    pub fn predict(&mut self, obs: &[f32], out: &mut [f32]) {
        let d = self.net.in_dim();
        let chunk = self.ws.max_rows();
        for (o, v) in obs.chunks(chunk * d).zip(out.chunks_mut(chunk)) {
            v.copy_from_slice(self.net.forward(&mut self.ws, o));
        }
    }

    /// `iters` full-batch Adam steps on mean (V(s) - ret)^2; returns the last step's loss.
    pub fn fit(&mut self, obs: &[f32], ret: &[f32], iters: usize) -> f32 {
        let n = ret.len();
        let mut loss = 0.0;
        for _ in 0..iters {
            let v = self.net.forward(&mut self.ws, obs);
            let mut l = 0.0f64;
            for r in 0..n {
                let e = v[r] - ret[r];
                l += (e * e) as f64;
                self.d_out[r] = 2.0 * e / n as f32;
            }
            loss = (l / n as f64) as f32;
            self.net.backward(&mut self.ws, &self.d_out[..n], GradMode::Overwrite);
            let (p, g) = self.net.params_and_grads_mut();
            self.opt.step(p, g);
        }
        loss
    }
}

impl Checkpointed for ValueFunction {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        self.net.save(prefix, store);
        self.opt.save(&format!("{prefix}.adam"), store);
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> Result<()> {
        self.net.load(prefix, store)?;
        self.opt.load(&format!("{prefix}.adam"), store)
    }
}

/// Running mean and variance of the observations (the parallel merge of Chan et al. 1979, as
/// SB3's `RunningMeanStd`), updated with each step's K observations before they are normalised
/// as (obs - mean) / std, std = sqrt(var + 1e-8), in f32 exactly as the export's reader does.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ObsNormalizer {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub count: f64,
    #[serde(skip)]
    mean32: Vec<f32>,
    #[serde(skip)]
    std32: Vec<f32>,
}

impl ObsNormalizer {
    pub fn new(dim: usize) -> Self {
        ObsNormalizer { mean: vec![0.0; dim], var: vec![1.0; dim], count: 1e-4, mean32: vec![], std32: vec![] }
            .refreshed()
    }

    /// With the f32 mean and std recomputed (after deserialising).
    pub fn refreshed(mut self) -> Self {
        self.mean32 = self.mean.iter().map(|&m| m as f32).collect();
        self.std32 = self.var.iter().map(|&v| (v + 1e-8).sqrt() as f32).collect();
        self
    }

    /// Merge the rows of `obs` `[rows, dim]` into the statistics.
    pub fn update(&mut self, obs: &[f64]) {
        let d = self.mean.len();
        let rows = (obs.len() / d) as f64;
        let tot = self.count + rows;
        for j in 0..d {
            let bm = obs.chunks_exact(d).map(|o| o[j]).sum::<f64>() / rows;
            let bv = obs.chunks_exact(d).map(|o| (o[j] - bm).powi(2)).sum::<f64>() / rows;
            let delta = bm - self.mean[j];
            let m2 = self.var[j] * self.count + bv * rows + delta * delta * self.count * rows / tot;
            self.mean[j] += delta * rows / tot;
            self.var[j] = m2 / tot;
            self.mean32[j] = self.mean[j] as f32;
            self.std32[j] = (self.var[j] + 1e-8).sqrt() as f32;
        }
        self.count = tot;
    }

    /// The f32 (mean, std) the observations are normalised with (the export's `obs_mean`, `obs_std`).
    pub fn stats(&self) -> (&[f32], &[f32]) {
        (&self.mean32, &self.std32)
    }
}

/// `obs` (rows of f64) as the policy's f32 input: normalised when `norm` is given.
fn normalize(norm: Option<&ObsNormalizer>, obs: &[f64], out: &mut [f32]) {
    match norm {
        Some(n) => {
            let d = n.mean32.len();
            for (k, (o, &x)) in out.iter_mut().zip(obs).enumerate() {
                *o = (x as f32 - n.mean32[k % d]) / n.std32[k % d];
            }
        }
        None => out.iter_mut().zip(obs).for_each(|(o, &x)| *o = x as f32),
    }
}

/// How a stored transition's path goes on.
#[derive(Debug, Clone, Copy, PartialEq)]
enum PathEnd {
    /// The next row of the same env is its successor.
    Continue,
    /// The episode terminated: the final value is 0.
    Terminal,
    /// The path was cut: the final value is V of bootstrap observation `b`.
    Bootstrap(usize),
}

/// One epoch of experience: env i's transitions (normalised observation, unclipped action,
/// reward) in rows i*T.. during the rollout, made contiguous (rows 0..n) by [`EpochBatch::finish`],
/// which also computes the values, the GAE-lambda advantages (normalised to mean 0, std 1) and
/// the rewards-to-go. All buffers are allocated once.
pub struct EpochBatch {
    k: usize,
    t: usize,
    od: usize,
    ad: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    end: Vec<PathEnd>,
    len: Vec<usize>,
    start: Vec<usize>,
    boot_obs: Vec<f32>,
    n_boot: usize,
    val: Vec<f32>,
    boot_val: Vec<f32>,
    adv: Vec<f32>,
    ret: Vec<f32>,
    /// Transitions in the epoch (K T minus the dropped ones), after `finish`.
    pub n: usize,
}

impl EpochBatch {
    /// Room for `t` transitions of each of `k` envs.
    pub fn new(k: usize, t: usize, od: usize, ad: usize) -> Self {
        let (n, nb) = (k * t, k * t + k);
        EpochBatch {
            k,
            t,
            od,
            ad,
            obs: vec![0.0; n * od],
            act: vec![0.0; n * ad],
            rew: vec![0.0; n],
            end: vec![PathEnd::Continue; n],
            len: vec![0; k],
            start: vec![0; k],
            boot_obs: vec![0.0; nb * od],
            n_boot: 0,
            val: vec![0.0; n],
            boot_val: vec![0.0; nb],
            adv: vec![0.0; n],
            ret: vec![0.0; n],
            n: 0,
        }
    }

    pub fn clear(&mut self) {
        self.len.fill(0);
        self.n_boot = 0;
        self.n = 0;
    }

    /// Store env `i`'s transition from observation `obs` with unclipped action `act`.
    pub fn push(&mut self, i: usize, obs: &[f32], act: &[f32], rew: f32) {
        let r = i * self.t + self.len[i];
        assert!(self.len[i] < self.t, "env {i}: more than {} transitions in an epoch", self.t);
        self.obs[r * self.od..(r + 1) * self.od].copy_from_slice(obs);
        self.act[r * self.ad..(r + 1) * self.ad].copy_from_slice(act);
        self.rew[r] = rew;
        self.end[r] = PathEnd::Continue;
        self.len[i] += 1;
    }

    /// Env `i`'s open path's last row, if it has one.
    fn open_row(&self, i: usize) -> Option<usize> {
        let r = (i * self.t + self.len[i]).checked_sub(1).filter(|_| self.len[i] > 0)?;
        (self.end[r] == PathEnd::Continue).then_some(r)
    }

    /// Env `i`'s last transition ended in a terminal state.
    pub fn terminate(&mut self, i: usize) {
        if let Some(r) = self.open_row(i) {
            self.end[r] = PathEnd::Terminal;
        }
    }

    /// Env `i`'s open path (if any) is cut before `next_obs`: bootstrap from V(next_obs).
    pub fn cut(&mut self, i: usize, next_obs: &[f32]) {
        if let Some(r) = self.open_row(i) {
            let b = self.n_boot;
            self.boot_obs[b * self.od..(b + 1) * self.od].copy_from_slice(next_obs);
            self.n_boot += 1;
            self.end[r] = PathEnd::Bootstrap(b);
        }
    }

    /// Close the epoch (every path must have been ended): rows made contiguous, values
    /// V(s_t), GAE-lambda advantages A_t = sum_l (gamma lam)^l delta_{t+l} with
    /// delta_t = r_t + gamma V(s_{t+1}) - V(s_t) (Schulman et al. 2016, eq. 16), normalised, and
    /// rewards-to-go R_t = sum_l gamma^l r_{t+l} (+ gamma^L V(s_last) on a cut path).
    pub fn finish(&mut self, gamma: f32, lam: f32, vf: &mut ValueFunction) {
        let (od, ad) = (self.od, self.ad);
        let mut n = 0;
        for i in 0..self.k {
            let (from, len) = (i * self.t, self.len[i]);
            self.start[i] = n;
            if from != n {
                self.obs.copy_within(from * od..(from + len) * od, n * od);
                self.act.copy_within(from * ad..(from + len) * ad, n * ad);
                self.rew.copy_within(from..from + len, n);
                self.end.copy_within(from..from + len, n);
            }
            n += len;
        }
        self.n = n;
        vf.predict(&self.obs[..n * od], &mut self.val[..n]);
        vf.predict(&self.boot_obs[..self.n_boot * od], &mut self.boot_val[..self.n_boot]);
        let (g, gl) = (gamma as f64, (gamma * lam) as f64);
        for i in 0..self.k {
            let (mut adv, mut ret) = (0.0f64, 0.0f64);
            for r in (self.start[i]..self.start[i] + self.len[i]).rev() {
                let (next_v, cont) = match self.end[r] {
                    PathEnd::Continue => (self.val[r + 1] as f64, true),
                    PathEnd::Terminal => (0.0, false),
                    PathEnd::Bootstrap(b) => (self.boot_val[b] as f64, false),
                };
                let delta = self.rew[r] as f64 + g * next_v - self.val[r] as f64;
                adv = delta + if cont { gl * adv } else { 0.0 };
                ret = self.rew[r] as f64 + g * if cont { ret } else { next_v };
                self.adv[r] = adv as f32;
                self.ret[r] = ret as f32;
            }
        }
        let mean = self.adv[..n].iter().map(|&a| a as f64).sum::<f64>() / n.max(1) as f64;
        let var = self.adv[..n].iter().map(|&a| (a as f64 - mean).powi(2)).sum::<f64>() / n.max(1) as f64;
        let std = var.sqrt().max(1e-8);
        self.adv[..n].iter_mut().for_each(|a| *a = ((*a as f64 - mean) / std) as f32);
    }

    /// Observations `[n, obs_dim]` (normalised as the policy saw them).
    pub fn obs(&self) -> &[f32] {
        &self.obs[..self.n * self.od]
    }
    /// Unclipped sampled actions `[n, act_dim]`.
    pub fn act(&self) -> &[f32] {
        &self.act[..self.n * self.ad]
    }
    /// Normalised advantages `[n]`.
    pub fn adv(&self) -> &[f32] {
        &self.adv[..self.n]
    }
    /// Rewards-to-go `[n]` (the value targets).
    pub fn ret(&self) -> &[f32] {
        &self.ret[..self.n]
    }
    /// Mean of V(s_t) over the epoch (before the value update).
    pub fn mean_value(&self) -> f32 {
        self.val[..self.n].iter().sum::<f32>() / self.n.max(1) as f32
    }
}

/// The on-policy algorithm being trained.
pub enum OnPolicyLearner {
    Ppo(Box<Ppo>),
    Trpo(Box<Trpo>),
}

impl OnPolicyLearner {
    pub fn new(
        cfg: &TrainConfig,
        od: usize,
        low: &[f64],
        high: &[f64],
        rows: usize,
        rng: &mut impl Rng,
    ) -> Result<Self> {
        let threads = learner_threads(cfg);
        Ok(match cfg.algo.as_str() {
            "ppo" => OnPolicyLearner::Ppo(Box::new(Ppo::new(cfg.ppo.clone(), od, low, high, rows, threads, rng))),
            "trpo" => OnPolicyLearner::Trpo(Box::new(Trpo::new(cfg.trpo.clone(), od, low, high, rows, threads, rng))),
            other => bail!("{other} is not an on-policy algorithm"),
        })
    }

    pub fn policy(&self) -> &DiagGaussian {
        match self {
            OnPolicyLearner::Ppo(p) => &p.policy,
            OnPolicyLearner::Trpo(t) => &t.policy,
        }
    }

    pub fn vf_mut(&mut self) -> &mut ValueFunction {
        match self {
            OnPolicyLearner::Ppo(p) => &mut p.vf,
            OnPolicyLearner::Trpo(t) => &mut t.vf,
        }
    }

    pub fn update(&mut self, batch: &EpochBatch) -> UpdateStats {
        match self {
            OnPolicyLearner::Ppo(p) => p.update(batch),
            OnPolicyLearner::Trpo(t) => t.update(batch),
        }
    }
}

impl Checkpointed for OnPolicyLearner {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        match self {
            OnPolicyLearner::Ppo(p) => p.save(prefix, store),
            OnPolicyLearner::Trpo(t) => t.save(prefix, store),
        }
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> Result<()> {
        match self {
            OnPolicyLearner::Ppo(p) => p.load(prefix, store),
            OnPolicyLearner::Trpo(t) => t.load(prefix, store),
        }
    }
}

/// (gamma, lam, steps_per_epoch, normalize_obs) of the configured on-policy algorithm.
fn epoch_settings(cfg: &TrainConfig) -> (f32, f32, usize, bool) {
    match cfg.algo.as_str() {
        "ppo" => (cfg.ppo.gamma, cfg.ppo.lam, cfg.ppo.steps_per_epoch, cfg.ppo.normalize_obs),
        _ => (cfg.trpo.gamma, cfg.trpo.lam, cfg.trpo.steps_per_epoch, cfg.trpo.normalize_obs),
    }
}

/// The env, learner, epoch buffer, normaliser and action generator of an on-policy run, without
/// its files: [`OnPolicyCore::epoch`] is one rollout and one update (`rl bench update` times it).
pub struct OnPolicyCore {
    pub cfg: TrainConfig,
    pub venv: VecEnv,
    pub learner: OnPolicyLearner,
    pub batch: EpochBatch,
    pub norm: Option<ObsNormalizer>,
    pub act_rng: ChaCha8Rng,
    pub step: usize,
    pub episodes: usize,
    pub dropped: usize,
    pub recent_returns: VecDeque<f64>,
    gamma: f32,
    lam: f32,
    per_env: usize,
    gw: GaussianWorkspace,
    obs32: Vec<f32>,
    next32: Vec<f32>,
    act32: Vec<f32>,
    act64: Vec<f64>,
    eval_venv: VecEnv,
    eval_gw: GaussianWorkspace,
    eval_obs32: Vec<f32>,
    eval_act: Vec<f64>,
}

impl OnPolicyCore {
    /// The objects of a run of `cfg` at step 0 (envs reset with `cfg.seed`).
    pub fn new(cfg: &TrainConfig) -> Result<Self> {
        cfg.validate()?;
        if !is_on_policy(&cfg.algo) {
            bail!("{} is not an on-policy algorithm", cfg.algo);
        }
        let (gamma, lam, steps_per_epoch, normalize_obs) = epoch_settings(cfg);
        let k = cfg.envs;
        let per_env = steps_per_epoch / k;
        if per_env == 0 {
            bail!("{}.steps_per_epoch ({steps_per_epoch}) must be at least envs ({k})", cfg.algo);
        }
        let mut venv = VecEnv::new(&cfg.env, &cfg.env_kwargs, k)?;
        venv.reset(Some(cfg.seed));
        let (od, ad) = (venv.obs_dim(), venv.action_dim());
        let space = venv.action_space().clone();
        let mut init_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::INIT);
        let learner = OnPolicyLearner::new(cfg, od, &space.low, &space.high, k * per_env, &mut init_rng)?;
        let e = cfg.eval_episodes;
        let (gw, eval_gw) = (learner.policy().workspace(k, 1), learner.policy().workspace(e, 1));
        Ok(OnPolicyCore {
            batch: EpochBatch::new(k, per_env, od, ad),
            norm: normalize_obs.then(|| ObsNormalizer::new(od)),
            act_rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::ACT),
            step: 0,
            episodes: 0,
            dropped: 0,
            recent_returns: VecDeque::new(),
            gamma,
            lam,
            per_env,
            gw,
            obs32: vec![0.0; k * od],
            next32: vec![0.0; od],
            act32: vec![0.0; k * ad],
            act64: vec![0.0; k * ad],
            eval_venv: VecEnv::new(&cfg.env, &cfg.env_kwargs, e)?,
            eval_gw,
            eval_obs32: vec![0.0; e * od],
            eval_act: vec![0.0; e * ad],
            venv,
            learner,
            cfg: cfg.clone(),
        })
    }

    /// Env steps of one epoch over all envs (steps_per_epoch rounded down to a multiple of K).
    pub fn steps_per_epoch(&self) -> usize {
        self.per_env * self.cfg.envs
    }

    /// One epoch: the rollout of steps_per_epoch / K steps per env, then the update. `on_step`
    /// gets the step count after each vectorised step. When `stop` is raised during the rollout
    /// the epoch is abandoned and everything put back as it was at its start: `Ok(None)`.
    pub fn epoch(&mut self, stop: &AtomicBool, on_step: &mut dyn FnMut(usize)) -> Result<Option<UpdateStats>> {
        let (k, od, ad) = (self.cfg.envs, self.venv.obs_dim(), self.venv.action_dim());
        let start = (self.venv.snapshot(), self.act_rng.clone(), self.norm.clone());
        let counters = (self.step, self.episodes, self.dropped, self.recent_returns.clone());
        self.batch.clear();
        for _ in 0..self.per_env {
            if stop.load(Ordering::SeqCst) {
                self.venv.restore(&start.0)?;
                (self.act_rng, self.norm) = (start.1, start.2);
                (self.step, self.episodes, self.dropped, self.recent_returns) = counters;
                return Ok(None);
            }
            if let Some(n) = &mut self.norm {
                n.update(self.venv.obs());
            }
            normalize(self.norm.as_ref(), self.venv.obs(), &mut self.obs32);
            let policy = self.learner.policy();
            policy.sample(&mut self.gw, &self.obs32, &mut self.act_rng, &mut self.act32, &mut self.act64);
            self.venv.step(&self.act64)?;
            for i in 0..k {
                let o = &self.obs32[i * od..(i + 1) * od];
                if self.venv.infos()[i].unstable {
                    // An exploded simulation: drop the transition, cut the path where it started.
                    self.dropped += 1;
                    self.batch.cut(i, o);
                } else {
                    self.batch.push(i, o, &self.act32[i * ad..(i + 1) * ad], self.venv.rewards()[i] as f32);
                    if self.venv.terminated()[i] {
                        self.batch.terminate(i);
                    } else if self.venv.truncated()[i] {
                        normalize(self.norm.as_ref(), self.venv.final_obs_row(i), &mut self.next32);
                        self.batch.cut(i, &self.next32);
                    }
                }
                if self.venv.done(i) {
                    self.episodes += 1;
                    self.recent_returns.push_back(self.venv.final_returns()[i]);
                    if self.recent_returns.len() > 10 {
                        self.recent_returns.pop_front();
                    }
                }
            }
            self.step += k;
            on_step(self.step);
        }
        // The epoch's end cuts the open paths at the current observations.
        normalize(self.norm.as_ref(), self.venv.obs(), &mut self.obs32);
        for i in 0..k {
            self.batch.cut(i, &self.obs32[i * od..(i + 1) * od]);
        }
        self.batch.finish(self.gamma, self.lam, self.learner.vf_mut());
        if self.batch.n == 0 {
            return Ok(Some(UpdateStats::default()));
        }
        Ok(Some(self.learner.update(&self.batch)))
    }

    /// Mean and standard deviation of `eval_episodes` deterministic episodes (actions
    /// clip(mu, low, high), the normaliser frozen) on separate envs, instance i seeded `seed + i`.
    pub fn evaluate(&mut self, seed: u64) -> Result<(f64, f64)> {
        let e = self.cfg.eval_episodes;
        self.eval_venv.reset(Some(seed));
        let mut ret = vec![0.0f64; e];
        let mut done = vec![false; e];
        while done.iter().any(|d| !d) {
            normalize(self.norm.as_ref(), self.eval_venv.obs(), &mut self.eval_obs32);
            self.learner.policy().act_deterministic(&mut self.eval_gw, &self.eval_obs32, &mut self.eval_act);
            self.eval_venv.step(&self.eval_act)?;
            for i in 0..e {
                if !done[i] {
                    ret[i] += self.eval_venv.rewards()[i];
                    done[i] = self.eval_venv.done(i);
                }
            }
        }
        let mean = ret.iter().sum::<f64>() / e as f64;
        let var = ret.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / e as f64;
        Ok((mean, var.sqrt()))
    }

    /// The policy file of the current policy (with the normaliser's statistics when on).
    pub fn export(&self) -> ExportedPolicy {
        self.learner.policy().export(&self.cfg.env, &self.cfg.algo, self.norm.as_ref().map(|n| n.stats()))
    }
}

/// Counters, generators, normaliser and env episodes of an on-policy run at an epoch boundary:
/// `checkpoint/state.json`, beside `learner.safetensors` (networks and Adam moments).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct OnPolicyState {
    pub format: String,
    /// The run's seed (its evaluations' seeds derive from it); a resume follows it over
    /// config.toml's. Absent in checkpoints written before it was recorded.
    #[serde(default)]
    pub seed: Option<u64>,
    pub env: String,
    pub algo: String,
    pub step: usize,
    pub episodes: usize,
    pub dropped_unstable: usize,
    pub recent_returns: Vec<f64>,
    pub last_eval: Option<(f64, f64)>,
    pub last_eval_step: Option<usize>,
    pub best_eval: Option<f64>,
    pub next_eval: usize,
    pub next_ckpt: usize,
    pub wall_s: f64,
    /// The last update's statistics: q_loss (value loss), pi_loss, scale (KL), log_std, mean_q (mean V).
    pub stats: Vec<Option<f32>>,
    pub act_rng: robots::RngState,
    pub normalizer: Option<ObsNormalizer>,
    pub venv: robots::VecEnvState,
}

/// An on-policy training run in progress (the on-policy counterpart of [`crate::train::Trainer`]).
pub struct OnPolicyTrainer {
    core: OnPolicyCore,
    out: PathBuf,
    last_eval: Option<(f64, f64)>,
    last_eval_step: Option<usize>,
    best_eval: Option<f64>,
    next_eval: usize,
    next_ckpt: usize,
    stats: UpdateStats,
    wall_before: f64,
}

impl OnPolicyTrainer {
    /// A fresh run of `cfg` into `out` (creates it; writes `config.toml` and the metrics header).
    pub fn new(cfg: &TrainConfig, out: &Path) -> Result<Self> {
        let core = OnPolicyCore::new(cfg)?;
        crate::rundir::create(out, cfg)?;
        Ok(Self::around(core, out))
    }

    fn around(core: OnPolicyCore, out: &Path) -> Self {
        OnPolicyTrainer {
            out: out.to_path_buf(),
            last_eval: None,
            last_eval_step: None,
            best_eval: None,
            next_eval: core.cfg.eval_every.max(1),
            next_ckpt: core.cfg.checkpoint_every.max(1),
            stats: UpdateStats::default(),
            wall_before: 0.0,
            core,
        }
    }

    /// Continue the run in `out` from its checkpoint (`checkpoint/`, or `checkpoint.old/` after a
    /// crash between the renames), with its own `config.toml`; `steps` changes the total.
    /// metrics.csv keeps its rows up to the checkpoint.
    pub fn resume(out: &Path, steps: Option<usize>) -> Result<Self> {
        let mut cfg = crate::rundir::load_config(out, steps)?;
        let dir = crate::rundir::find_checkpoint(out)?;
        let state_path = dir.join("state.json");
        let st: OnPolicyState = serde_json::from_str(&std::fs::read_to_string(&state_path)?)
            .with_context(|| format!("{}: not an on-policy checkpoint", state_path.display()))?;
        crate::rundir::follow_checkpoint_seed(&mut cfg, st.seed, &state_path);
        if st.format != ONPOLICY_CHECKPOINT_FORMAT {
            bail!("{}: format {:?}, expected {ONPOLICY_CHECKPOINT_FORMAT:?}", state_path.display(), st.format);
        }
        if st.env != cfg.env || st.algo != cfg.algo {
            bail!(
                "{}: checkpoint of {} on {}, config.toml says {} on {}",
                state_path.display(),
                st.algo,
                st.env,
                cfg.algo,
                cfg.env
            );
        }
        let mut core = OnPolicyCore::new(&cfg)?;
        let lpath = dir.join("learner.safetensors");
        let bytes = std::fs::read(&lpath).with_context(|| format!("cannot read {}", lpath.display()))?;
        let store = TensorStore::from_bytes(&bytes).with_context(|| lpath.display().to_string())?;
        core.learner.load("", &store).with_context(|| lpath.display().to_string())?;
        core.venv.restore(&st.venv).with_context(|| state_path.display().to_string())?;
        core.act_rng = st.act_rng.to_rng().map_err(|e| anyhow::anyhow!("{}: {e}", state_path.display()))?;
        if core.norm.is_some() != st.normalizer.is_some() {
            bail!("{}: the observation normaliser does not match normalize_obs", state_path.display());
        }
        core.norm = st.normalizer.map(ObsNormalizer::refreshed);
        (core.step, core.episodes, core.dropped) = (st.step, st.episodes, st.dropped_unstable);
        core.recent_returns = st.recent_returns.into_iter().collect();
        let mut t = Self::around(core, out);
        (t.last_eval, t.last_eval_step, t.best_eval) = (st.last_eval, st.last_eval_step, st.best_eval);
        (t.next_eval, t.next_ckpt, t.wall_before) = (st.next_eval, st.next_ckpt, st.wall_s);
        t.stats = crate::rundir::stats_from_state(&st.stats);
        crate::rundir::truncate_metrics(out, st.step)?;
        Ok(t)
    }

    pub fn config(&self) -> &TrainConfig {
        &self.core.cfg
    }

    /// The run's policy as it stands, in the export format.
    pub fn export(&self) -> ExportedPolicy {
        self.core.export()
    }

    pub fn step(&self) -> usize {
        self.core.step
    }

    /// Run epochs until `cfg.steps` (or `stop_at_return`, or `stop`) on a rayon pool of the
    /// learner's threads.
    pub fn run(&mut self, opts: &RunOptions, stop: Arc<AtomicBool>) -> Result<RunSummary> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(learner_threads(&self.core.cfg)).build()?;
        pool.install(|| self.run_loop(opts, &stop))
    }

    fn run_loop(&mut self, opts: &RunOptions, stop: &AtomicBool) -> Result<RunSummary> {
        let cfg = self.core.cfg.clone();
        let mut log =
            crate::rundir::RunLog::open(&self.out, cfg.steps, self.core.step, self.wall_before, opts.progress)?;
        let mut interrupted = false;
        while self.core.step < cfg.steps {
            let mut on_step = |s: usize| log.set_position(s);
            match self.core.epoch(stop, &mut on_step)? {
                Some(stats) => self.stats = stats,
                None => interrupted = true,
            }
            let stop_now = interrupted || stop.load(Ordering::SeqCst);
            let step = self.core.step;
            if (step >= self.next_eval || step >= cfg.steps || stop_now) && self.last_eval_step != Some(step) {
                let ev = self.core.evaluate(crate::rundir::eval_seed(cfg.seed, step))?;
                (self.last_eval, self.last_eval_step) = (Some(ev), Some(step));
                crate::rundir::save_policies(&self.out, &self.core.export(), ev.0, &mut self.best_eval)?;
                let (wall_s, fps) = log.clocks(step);
                let row = crate::rundir::MetricsRow {
                    step,
                    wall_s,
                    eval: ev,
                    stats: self.stats,
                    fps,
                    episodes: self.core.episodes,
                    train_return: crate::rundir::mean_or_nan(self.core.recent_returns.iter()),
                    bytes_per_transition: 0.0,
                    unstable: self.core.dropped,
                };
                log.write(&row, self.best_eval)?;
                crate::rundir::advance_past(&mut self.next_eval, step, cfg.eval_every);
                if cfg.stop_at_return.is_some_and(|t| ev.0 >= t) {
                    break;
                }
            }
            if step >= self.next_ckpt {
                crate::rundir::advance_past(&mut self.next_ckpt, step, cfg.checkpoint_every);
                self.write_checkpoint(log.wall_s())?;
            }
            if stop_now {
                interrupted = true;
                break;
            }
        }
        self.write_checkpoint(log.wall_s())?;
        self.wall_before = log.finish();
        Ok(RunSummary {
            steps: self.core.step,
            last_eval: self.last_eval,
            best_eval: self.best_eval,
            interrupted,
            dropped_unstable: self.core.dropped,
        })
    }

    /// Write `out/checkpoint/` (see [`crate::rundir::write_checkpoint`]): the exported policy,
    /// learner.safetensors and state.json.
    fn write_checkpoint(&self, wall_s: f64) -> Result<()> {
        crate::rundir::write_checkpoint(&self.out, |dir| {
            let c = &self.core;
            c.export().save(&dir.join("policy.safetensors"))?;
            let mut store = TensorStore::default();
            c.learner.save("", &mut store);
            crate::util::write_atomic(&dir.join("learner.safetensors"), &store.to_bytes()?)?;
            let st = &self.stats;
            let state = OnPolicyState {
                format: ONPOLICY_CHECKPOINT_FORMAT.into(),
                seed: Some(c.cfg.seed),
                env: c.cfg.env.clone(),
                algo: c.cfg.algo.clone(),
                step: c.step,
                episodes: c.episodes,
                dropped_unstable: c.dropped,
                recent_returns: c.recent_returns.iter().copied().collect(),
                last_eval: self.last_eval,
                last_eval_step: self.last_eval_step,
                best_eval: self.best_eval,
                next_eval: self.next_eval,
                next_ckpt: self.next_ckpt,
                wall_s,
                stats: crate::rundir::stats_to_state(st),
                act_rng: robots::RngState::of(&c.act_rng),
                normalizer: c.norm.clone(),
                venv: c.venv.snapshot(),
            };
            crate::util::write_atomic(&dir.join("state.json"), serde_json::to_string(&state)?.as_bytes())
        })
    }
}

/// Train from scratch into `out`.
pub fn run(cfg: &TrainConfig, out: &Path, opts: &RunOptions, stop: Arc<AtomicBool>) -> Result<RunSummary> {
    OnPolicyTrainer::new(cfg, out)?.run(opts, stop)
}
