//! Off-policy collection (otr, sac, td3, ddpg): each vectorised env step stores its K
//! transitions in the replay buffer, then the gradient steps due are taken on sampled batches.
//! Uniform random actions for `start_steps`, the learner's exploring actions after. Beside the
//! learner the collector may keep a running average of its policy's weights (`policy_average`),
//! evaluated and exported beside the policy and never acting.

use super::{Advance, Collect, CollectorState, Rollout};
use crate::algo::{Learner, OffPolicy};
use crate::config::TrainConfig;
use crate::data::{normalize, Batch, ObsNormalizer, ReplayBuffer};
use crate::format::ExportedPolicy;
use crate::nn::polyak::polyak_update;
use crate::policy::{PolicyWorkspace, SquashedGaussian};
use crate::run::Evaluation;
use crate::run::Tally;
use anyhow::{bail, Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::VecEnv;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// The file of a checkpoint that holds the running average of the policy, and its tensors' prefix.
const AVERAGE_FILE: &str = "average.safetensors";
const AVERAGE_PREFIX: &str = "average.net";

/// A squashed policy's deterministic actions for `obs`, through its f32 buffer `act32`.
fn act_squashed(policy: &SquashedGaussian, pw: &mut PolicyWorkspace, act32: &mut [f32], obs: &[f32], act: &mut [f64]) {
    policy.act_deterministic(pw, obs, act32);
    for (a, &x) in act.iter_mut().zip(act32.iter()) {
        *a = x as f64;
    }
}

/// The env, learner, replay buffer and generators of an off-policy run.
pub struct OffPolicyCollector {
    cfg: TrainConfig,
    pub rollout: Rollout,
    pub learner: Box<dyn OffPolicy>,
    pub buffer: ReplayBuffer,
    /// The Polyak average of the policy's network (`policy_average` > 0): weights only, its
    /// optimiser state is the copy's and unused.
    average: Option<SquashedGaussian>,
    /// The observation statistics when the learner asks for normalised observations.
    norm: Option<ObsNormalizer>,
    batch: Batch,
    pw: PolicyWorkspace,
    upd_rng: ChaCha8Rng,
    prev_obs: Vec<f64>,
    obs32: Vec<f32>,
    act32: Vec<f32>,
    act: Vec<f64>,
    eval: Evaluation,
    /// The evaluation's policy workspace and f32 actions.
    eval_pw: PolicyWorkspace,
    eval_act32: Vec<f32>,
}

impl OffPolicyCollector {
    /// The objects of a run of `cfg` at step 0 (envs reset with `cfg.seed`).
    pub fn new(cfg: &TrainConfig) -> Result<Self> {
        let k = cfg.envs;
        let rollout = Rollout::new(cfg)?;
        let venv = &rollout.venv;
        let (od, ad) = (venv.obs_dim(), venv.action_dim());
        let learner = learner_for_run(cfg, venv)?;
        let norm = learner.normalize_obs().then(|| {
            let mut n = ObsNormalizer::new(od);
            n.update(venv.obs());
            n
        });
        let eval = Evaluation::new(cfg)?;
        Ok(OffPolicyCollector {
            eval_pw: learner.policy().workspace(eval.episodes()),
            eval_act32: vec![0.0; eval.episodes() * ad],
            eval,
            norm,
            average: (cfg.policy_average > 0.0).then(|| learner.policy().clone()),
            buffer: ReplayBuffer::new(cfg.buffer_size, k, od, ad),
            batch: Batch::new(learner.batch_size(), od, ad),
            pw: learner.policy().workspace(k),
            learner,
            upd_rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::UPDATE),
            prev_obs: venv.obs().to_vec(),
            obs32: vec![0.0; k * od],
            act32: vec![0.0; k * ad],
            act: vec![0.0; k * ad],
            rollout,
            cfg: cfg.clone(),
        })
    }
}

impl OffPolicyCollector {
    /// `policy` in the export format, with the normaliser's statistics when on.
    fn exported(&self, policy: &SquashedGaussian) -> ExportedPolicy {
        let mut e = ExportedPolicy::from_policy(policy, &self.cfg.env, self.cfg.algo.name());
        if let Some(n) = &self.norm {
            let (m, s) = n.stats();
            (e.obs_mean, e.obs_std) = (Some(m.to_vec()), Some(s.to_vec()));
        }
        e
    }
}

/// Store the K transitions of the vectorised step just taken from `prev_obs` with actions `act`
/// (as the buffer should keep them) and count its finished episodes, each also given to
/// `on_episode(return, length)`. A transition of an exploded simulation (`info.unstable`: the env
/// rolled back and ended the episode) is kept out of the buffer and its stream ended where it was.
pub(crate) fn store_step(
    buffer: &mut ReplayBuffer,
    venv: &VecEnv,
    prev_obs: &[f64],
    act: &[f64],
    tally: &mut Tally,
    mut on_episode: impl FnMut(f64, usize),
) -> Result<()> {
    let (od, ad) = (venv.obs_dim(), venv.action_dim());
    for i in 0..venv.num_envs() {
        if venv.infos()[i].unstable {
            tally.dropped += 1;
            buffer.cut(i);
        } else {
            buffer
                .add(
                    i,
                    &prev_obs[i * od..(i + 1) * od],
                    &act[i * ad..(i + 1) * ad],
                    venv.rewards()[i],
                    venv.final_obs_row(i),
                    venv.terminated()[i],
                    venv.done(i),
                )
                .with_context(|| format!("step {}: env {i} produced a transition the buffer refuses", tally.step))?;
        }
        if venv.done(i) {
            let (ret, len) = (venv.final_returns()[i], venv.final_lengths()[i]);
            tally.episode_ended(ret);
            on_episode(ret, len);
        }
    }
    Ok(())
}

/// The learner a run of `cfg` starts from: the networks initialised from the run's seed.
pub(crate) fn learner_for_run(cfg: &TrainConfig, venv: &VecEnv) -> Result<Box<dyn OffPolicy>> {
    let space = venv.action_space();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::INIT);
    Learner::off_policy(cfg, &cfg.learner_spec(venv.obs_dim(), &space.low, &space.high, 0), &mut rng)
}

impl Collect for OffPolicyCollector {
    fn tally(&self) -> &Tally {
        &self.rollout.tally
    }

    fn tally_mut(&mut self) -> &mut Tally {
        &mut self.rollout.tally
    }

    fn advance(&mut self, _stop: &AtomicBool, on_step: &mut dyn FnMut(usize)) -> Result<Advance> {
        let cfg = &self.cfg;
        let (k, ad) = (cfg.envs, self.rollout.venv.action_dim());
        if self.rollout.tally.step < cfg.start_steps {
            let space = self.rollout.venv.action_space();
            for i in 0..k * ad {
                let j = i % ad;
                self.act[i] = self.rollout.act_rng.random_range(space.low[j]..space.high[j]);
            }
        } else {
            normalize(self.norm.as_ref(), &self.prev_obs, &mut self.obs32);
            self.learner.explore(&mut self.pw, &self.obs32, &mut self.rollout.act_rng, &mut self.act32);
            for (a, &x) in self.act.iter_mut().zip(&self.act32) {
                *a = x as f64;
            }
        }
        self.rollout.venv.step(&self.act)?;
        store_step(
            &mut self.buffer,
            &self.rollout.venv,
            &self.prev_obs,
            &self.act,
            &mut self.rollout.tally,
            |_, _| {},
        )?;
        self.prev_obs.copy_from_slice(self.rollout.venv.obs());
        if let Some(n) = &mut self.norm {
            n.update(self.rollout.venv.obs());
        }
        self.rollout.tally.step += k;
        // Learn: updates_per_step gradient steps per env step, taken after every
        // update_every-th loop iteration for the iterations since the last.
        let bs = self.learner.batch_size();
        let due = (self.rollout.tally.step / k).is_multiple_of(cfg.update_every);
        let mut stats = None;
        if due && self.rollout.tally.step >= cfg.update_after && self.buffer.len() >= bs.min(self.buffer.capacity()) {
            self.learner.set_progress(self.rollout.tally.step, cfg.steps);
            for _ in 0..k * cfg.updates_per_step * cfg.update_every {
                self.buffer.sample(&mut self.upd_rng, bs, &mut self.batch);
                if let Some(n) = &self.norm {
                    n.normalize_in_place(&mut self.batch.obs);
                    n.normalize_in_place(&mut self.batch.next_obs);
                }
                let st = self.learner.update(&self.batch, &mut self.upd_rng);
                self.rollout.tally.policy_step_kl(st.diag.kl);
                self.rollout.tally.policy_step_log_std_low(st.log_std_low);
                stats = Some(st);
                if let Some(avg) = &mut self.average {
                    polyak_update(avg.net.params_mut(), self.learner.policy().net.params(), cfg.policy_average as f32);
                }
            }
        }
        on_step(self.rollout.tally.step);
        Ok(Advance::Stepped(stats))
    }

    fn evaluate(&mut self, seed: u64) -> Result<(f64, f64)> {
        let (policy, pw, act32) = (self.learner.policy(), &mut self.eval_pw, &mut self.eval_act32);
        self.eval.run(self.norm.as_ref(), seed, |obs, act| act_squashed(policy, pw, act32, obs, act))
    }

    fn evaluate_average(&mut self, seed: u64) -> Result<Option<(f64, f64)>> {
        let Some(avg) = &self.average else { return Ok(Some((f64::NAN, f64::NAN))) };
        let (pw, act32) = (&mut self.eval_pw, &mut self.eval_act32);
        Ok(Some(self.eval.run(self.norm.as_ref(), seed, |obs, act| act_squashed(avg, pw, act32, obs, act))?))
    }

    fn export(&self) -> ExportedPolicy {
        self.exported(self.learner.policy())
    }

    fn export_average(&self) -> Option<ExportedPolicy> {
        Some(self.exported(self.average.as_ref()?))
    }

    fn bytes_per_transition(&self) -> f64 {
        self.buffer.bytes_per_transition()
    }

    fn save(&self, dir: &Path) -> Result<CollectorState> {
        crate::run::checkpoint::save_learner(dir, self.learner.as_ref())?;
        crate::util::write_atomic(&dir.join("buffer.bin"), &self.buffer.to_bytes())?;
        if let Some(avg) = &self.average {
            crate::run::checkpoint::save_tensors(&dir.join(AVERAGE_FILE), AVERAGE_PREFIX, &avg.net)?;
        }
        Ok(CollectorState {
            act_rng: robots::RngState::of(&self.rollout.act_rng),
            upd_rng: Some(robots::RngState::of(&self.upd_rng)),
            normalizer: self.norm.clone(),
            venv: self.rollout.venv.snapshot(),
        })
    }

    fn restore(&mut self, dir: &Path, st: &CollectorState, state_path: &Path) -> Result<()> {
        crate::run::checkpoint::load_learner(dir, self.learner.as_mut())?;
        if let Some(avg) = &mut self.average {
            // A checkpoint written without an average (before `policy_average` existed, or with it
            // 0) starts one from the policy as it stands.
            let path = dir.join(AVERAGE_FILE);
            if path.is_file() {
                crate::run::checkpoint::load_tensors(&path, AVERAGE_PREFIX, &mut avg.net)?;
            } else {
                *avg = self.learner.policy().clone();
            }
        }
        if self.norm.is_some() != st.normalizer.is_some() {
            bail!("{}: the observation normaliser does not match normalize_obs", state_path.display());
        }
        self.norm = st.normalizer.clone().map(ObsNormalizer::refreshed);
        self.buffer = crate::run::checkpoint::load_buffer(dir, &self.buffer)?;
        self.rollout.venv.restore(&st.venv).with_context(|| state_path.display().to_string())?;
        self.prev_obs.copy_from_slice(self.rollout.venv.obs());
        (self.rollout.act_rng, self.upd_rng) = st.replay_rngs(state_path)?;
        Ok(())
    }
}
