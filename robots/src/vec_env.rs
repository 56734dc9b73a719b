//! A vectorised env: K independent instances of one env id, stepped in parallel with rayon, with
//! batched, preallocated outputs and automatic resets. This is what the learners (off-policy
//! SAC/TD3-style loops and PPO) and `rl bench sim` step.
//!
//! # Layout
//!
//! Every batched buffer is indexed by instance `i` in `0..num_envs()`; vectors of vectors are
//! flattened row-major: `obs()[i * obs_dim..(i + 1) * obs_dim]` is instance `i`'s observation
//! (see [`VecEnv::obs_row`]), and the action slice given to [`VecEnv::step`] is
//! `num_envs() * action_dim()` long with instance `i`'s action at `i * action_dim`.
//!
//! # Automatic reset: same-step
//!
//! When instance `i`'s episode ends (terminated or truncated) in a call to [`VecEnv::step`], the
//! instance is reset *in the same call* (the convention of SB3's `VecEnv` and of CleanRL's
//! envpool-style loops, Gymnasium's `AutoresetMode.SAME_STEP`):
//! - [`VecEnv::obs`] row `i` holds the **new** episode's first observation (what the policy acts
//!   on next);
//! - [`VecEnv::final_obs`] row `i` holds the **last** observation of the ended episode (Gymnasium's
//!   `final_obs`, SB3's `terminal_observation`), so a learner can bootstrap from it on truncation;
//! - [`VecEnv::rewards`], [`VecEnv::terminated`], [`VecEnv::truncated`] and [`VecEnv::infos`]
//!   describe the step that ended the episode.
//!
//! For instances whose episode did not end, `final_obs` row `i` equals `obs` row `i`, so
//! `final_obs()` is always the true next observation of the transition just taken
//! (`(obs_before, action, rewards[i], final_obs[i], terminated[i])` is the replay-buffer tuple).
//!
//! # Automatic reset: next-step
//!
//! Gymnasium 1.x's vector envs default to *next-step* autoreset (`AutoresetMode.NEXT_STEP`),
//! which [`VecEnvBuilder::autoreset`] selects: the step that ends instance `i`'s episode leaves
//! its last observation in `obs` row `i` (and in `final_obs`); the next step ignores its action,
//! resets it and returns the first observation with reward 0, both flags false and the reset's
//! info, counting no episode.
//!
//! # Seeds and determinism
//!
//! `reset(Some(seed))` resets instance `i` with seed `seed + i` (wrapping); automatic resets and
//! `reset(None)` continue each instance's own reset-noise generator. The instances share nothing
//! mutable and rayon only decides which thread steps which instance, so the outputs for a given
//! seed and action sequence are bit-identical whatever the thread count. (An instance that was
//! never given a seed draws its reset noise from an OS-seeded generator, as a single env does.)
//!
//! # Cost
//!
//! All batch buffers are allocated at construction; `step` copies each instance's `Step::obs`
//! into them and allocates nothing else itself (the per-instance `Env::step` still returns its
//! observation and info by value).

use crate::env::{check_action, BoxSpace, Env, EnvError, Info};
use rayon::prelude::*;
use std::sync::Arc;

/// Which rayon pool steps the instances.
enum Pool {
    /// rayon's global pool (whatever thread count it was configured with).
    Global,
    /// A pool owned by this `VecEnv` or shared with the caller.
    Shared(Arc<rayon::ThreadPool>),
}

/// When an instance whose episode ended is reset (see the [module documentation](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Autoreset {
    /// In the step that ended the episode (SB3's and envpool-style loops; the learners').
    #[default]
    SameStep,
    /// In the step after it, which ignores the instance's action (Gymnasium 1.x's default).
    NextStep,
}

/// One instance and its running episode statistics.
struct Instance {
    env: Box<dyn Env>,
    /// The step's observation, before it is copied into the batch (room for obs_dim: no
    /// allocation per step).
    obs: Vec<f64>,
    /// Sum of rewards and number of steps of the current episode.
    ep_return: f64,
    ep_length: usize,
    /// Next-step autoreset: the episode ended in the last step, so the next step resets.
    pending_reset: bool,
}

/// Builder of a [`VecEnv`]: env id, keyword parameters, instance count and thread pool.
pub struct VecEnvBuilder {
    id: String,
    kwargs: serde_json::Map<String, serde_json::Value>,
    num_envs: usize,
    pool: Pool,
    threads: Option<usize>,
    autoreset: Autoreset,
}

impl VecEnvBuilder {
    /// When ended episodes are reset (default [`Autoreset::SameStep`]).
    pub fn autoreset(mut self, mode: Autoreset) -> Self {
        self.autoreset = mode;
        self
    }
    /// Keyword parameters for every instance (a JSON object, as `gymnasium.make` kwargs).
    pub fn kwargs(mut self, kwargs: serde_json::Map<String, serde_json::Value>) -> Self {
        self.kwargs = kwargs;
        self
    }
    /// Number of instances K (default 1).
    pub fn num_envs(mut self, k: usize) -> Self {
        self.num_envs = k;
        self
    }
    /// Step on a rayon pool of its own with this many threads (built by [`VecEnvBuilder::build`]).
    pub fn threads(mut self, threads: usize) -> Self {
        self.threads = Some(threads);
        self
    }
    /// Step on this pool (e.g. one shared by several `VecEnv`s or with the learner).
    pub fn pool(mut self, pool: Arc<rayon::ThreadPool>) -> Self {
        self.pool = Pool::Shared(pool);
        self.threads = None;
        self
    }
    /// Build the K instances with [`crate::make`]. They are not reset: call [`VecEnv::reset`]
    /// before the first [`VecEnv::step`].
    pub fn build(self) -> Result<VecEnv, EnvError> {
        let pool = match self.threads {
            Some(t) => Pool::Shared(Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t.max(1))
                    .thread_name(|i| format!("vec-env-{i}"))
                    .build()
                    .map_err(|e| EnvError::Kwarg { env: self.id.clone(), key: "threads".into(), msg: e.to_string() })?,
            )),
            None => self.pool,
        };
        // One model for all instances: build one env, clone the rest (they share its Arc<Model>).
        let mut envs = Vec::with_capacity(self.num_envs);
        if self.num_envs > 0 {
            let first = crate::registry::make(&self.id, &self.kwargs)?;
            for _ in 1..self.num_envs {
                envs.push(first.clone_box());
            }
            envs.insert(0, first);
        }
        let mut venv = VecEnv::with_pool(envs, pool)?;
        venv.autoreset = self.autoreset;
        Ok(venv)
    }
}

/// The episodes in progress of a [`VecEnv`], for checkpoints: each instance's
/// [`crate::EpisodeState`], the current observations and the running episode statistics.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VecEnvState {
    pub id: String,
    pub envs: Vec<crate::env::EpisodeState>,
    pub obs: Vec<f64>,
    pub ep_returns: Vec<f64>,
    pub ep_lengths: Vec<usize>,
    pub episodes: usize,
    /// Next-step autoreset: the instances whose next step resets them (empty: none; a snapshot
    /// from before the mode existed).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pending_reset: Vec<bool>,
}

/// K instances of one env, stepped in parallel, with batched outputs and same-step autoreset
/// (see the [module documentation](self)).
pub struct VecEnv {
    id: String,
    instances: Vec<Instance>,
    pool: Pool,
    autoreset: Autoreset,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    obs_dim: usize,
    action_dim: usize,
    /// Set by `reset`; `step` before it panics.
    was_reset: bool,
    /// Episodes finished (by termination or truncation) since construction.
    episodes: usize,
    obs: Vec<f64>,
    final_obs: Vec<f64>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    infos: Vec<Info>,
    final_returns: Vec<f64>,
    final_lengths: Vec<usize>,
}

impl VecEnv {
    /// Start building a `VecEnv` of env `id` (default: 1 instance, default kwargs, rayon's global
    /// pool).
    pub fn builder(id: &str) -> VecEnvBuilder {
        VecEnvBuilder {
            id: id.into(),
            kwargs: serde_json::Map::new(),
            num_envs: 1,
            pool: Pool::Global,
            threads: None,
            autoreset: Autoreset::SameStep,
        }
    }

    /// `k` instances of `make(id, kwargs)`, stepped on rayon's global pool.
    pub fn new(id: &str, kwargs: &serde_json::Map<String, serde_json::Value>, k: usize) -> Result<VecEnv, EnvError> {
        VecEnv::builder(id).kwargs(kwargs.clone()).num_envs(k).build()
    }

    /// Wrap already-built instances (e.g. with per-instance kwargs). They must share one id and
    /// the observation and action dimensions; stepped on `pool` or, if `None`, the global pool.
    pub fn from_envs(envs: Vec<Box<dyn Env>>, pool: Option<Arc<rayon::ThreadPool>>) -> Result<VecEnv, EnvError> {
        VecEnv::with_pool(envs, pool.map_or(Pool::Global, Pool::Shared))
    }

    fn with_pool(envs: Vec<Box<dyn Env>>, pool: Pool) -> Result<VecEnv, EnvError> {
        let bad = |msg: String| EnvError::Kwarg { env: "VecEnv".into(), key: "envs".into(), msg };
        let first = envs.first().ok_or_else(|| bad("a VecEnv needs at least one instance".into()))?;
        let (id, observation_space, action_space) =
            (first.id().to_string(), first.observation_space(), first.action_space());
        let (obs_dim, action_dim) = (observation_space.dim(), action_space.dim());
        if let Some(e) = envs.iter().find(|e| e.id() != id || e.obs_dim() != obs_dim || e.action_dim() != action_dim) {
            return Err(bad(format!(
                "instances differ: {id} (obs {obs_dim}, action {action_dim}) and {} (obs {}, action {})",
                e.id(),
                e.obs_dim(),
                e.action_dim()
            )));
        }
        if action_dim == 0 || obs_dim == 0 {
            return Err(bad(format!("{id}: empty observation or action space")));
        }
        let k = envs.len();
        let mut obs = Vec::with_capacity(k * obs_dim);
        for e in &envs {
            obs.extend(e.obs());
        }
        Ok(VecEnv {
            id,
            instances: envs
                .into_iter()
                .map(|env| Instance {
                    env,
                    obs: Vec::with_capacity(obs_dim),
                    ep_return: 0.0,
                    ep_length: 0,
                    pending_reset: false,
                })
                .collect(),
            pool,
            autoreset: Autoreset::SameStep,
            observation_space,
            action_space,
            obs_dim,
            action_dim,
            was_reset: false,
            episodes: 0,
            final_obs: obs.clone(),
            obs,
            rewards: vec![0.0; k],
            terminated: vec![false; k],
            truncated: vec![false; k],
            infos: vec![Info::default(); k],
            final_returns: vec![0.0; k],
            final_lengths: vec![0; k],
        })
    }

    /// Reset every instance: instance `i` with seed `seed + i` (wrapping) when a seed is given,
    /// otherwise continuing its own generator. Fills `obs` (and `final_obs`, equal to it) and
    /// `infos` with the reset observations and infos; clears rewards, flags and episode statistics.
    pub fn reset(&mut self, seed: Option<u64>) -> &[f64] {
        self.reset_where(seed, None)
    }

    /// Reset the instances `mask` selects (Gymnasium's `reset(options={"reset_mask": mask})`),
    /// instance `i` with seed `seed + i` when a seed is given; the others keep their episodes,
    /// observations and infos. Rewards, flags and episode statistics are cleared for the reset
    /// ones. Every instance must have been reset once before a step.
    ///
    /// # Errors
    /// A mask whose length is not `num_envs()`.
    pub fn reset_masked(&mut self, seed: Option<u64>, mask: &[bool]) -> Result<&[f64], EnvError> {
        if mask.len() != self.instances.len() {
            return Err(EnvError::Kwarg {
                env: self.id.clone(),
                key: "reset_mask".into(),
                msg: format!("{} entries for {} envs", mask.len(), self.instances.len()),
            });
        }
        Ok(self.reset_where(seed, Some(mask)))
    }

    fn reset_where(&mut self, seed: Option<u64>, mask: Option<&[bool]>) -> &[f64] {
        let d = self.obs_dim;
        let chosen = |i: usize| mask.is_none_or(|m| m[i]);
        if parallel(&self.pool, self.instances.len()) {
            let items = (
                self.instances.par_iter_mut(),
                self.obs.par_chunks_mut(d),
                self.final_obs.par_chunks_mut(d),
                self.infos.par_iter_mut(),
            );
            let run = || {
                items
                    .into_par_iter()
                    .enumerate()
                    .filter(|(i, _)| chosen(*i))
                    .for_each(|(i, item)| reset_one(i, seed, item))
            };
            match &self.pool {
                Pool::Shared(p) => p.install(run),
                Pool::Global => run(),
            }
        } else {
            for (i, inst) in self.instances.iter_mut().enumerate().filter(|(i, _)| chosen(*i)) {
                let r = i * d..(i + 1) * d;
                reset_one(i, seed, (inst, &mut self.obs[r.clone()], &mut self.final_obs[r], &mut self.infos[i]));
            }
        }
        for i in (0..self.instances.len()).filter(|&i| chosen(i)) {
            self.rewards[i] = 0.0;
            self.terminated[i] = false;
            self.truncated[i] = false;
            self.final_returns[i] = 0.0;
            self.final_lengths[i] = 0;
        }
        self.was_reset = true;
        &self.obs
    }

    /// Step every instance with its action (`actions` is `num_envs() * action_dim()` long,
    /// row-major), resetting the instances whose episode ended (same-step autoreset, see the
    /// module documentation). Results are in [`VecEnv::obs`], [`VecEnv::final_obs`],
    /// [`VecEnv::rewards`], [`VecEnv::terminated`], [`VecEnv::truncated`], [`VecEnv::infos`].
    ///
    /// Returns the number of episodes that ended in this step.
    ///
    /// # Errors
    /// [`EnvError::ActionLength`] (with the total lengths) or [`EnvError::ActionNotFinite`] (with
    /// the flat index: instance `index / action_dim()`); no instance is stepped then. An error
    /// from an instance's own `Env::step` on a valid action (a simulator error; not expected) is
    /// passed on, and the batch is then partially stepped.
    ///
    /// # Panics
    /// If [`VecEnv::reset`] was never called.
    pub fn step(&mut self, actions: &[f64]) -> Result<usize, EnvError> {
        check_action(actions, self.instances.len() * self.action_dim)?;
        assert!(self.was_reset, "VecEnv::step called before VecEnv::reset");
        let (d, a) = (self.obs_dim, self.action_dim);
        let ended = if parallel(&self.pool, self.instances.len()) {
            let items = (
                self.instances.par_iter_mut(),
                actions.par_chunks(a),
                self.obs.par_chunks_mut(d),
                self.final_obs.par_chunks_mut(d),
                self.rewards.par_iter_mut(),
                self.terminated.par_iter_mut(),
                self.truncated.par_iter_mut(),
                self.infos.par_iter_mut(),
                self.final_returns.par_iter_mut(),
                self.final_lengths.par_iter_mut(),
            );
            let mode = self.autoreset;
            let run = || items.into_par_iter().map(|item| step_one(mode, item)).try_reduce(|| 0, |x, y| Ok(x + y));
            match &self.pool {
                Pool::Shared(p) => p.install(run),
                Pool::Global => run(),
            }
        } else {
            let mut ended = 0;
            for (i, inst) in self.instances.iter_mut().enumerate() {
                let r = i * d..(i + 1) * d;
                ended += step_one(
                    self.autoreset,
                    (
                        inst,
                        &actions[i * a..(i + 1) * a],
                        &mut self.obs[r.clone()],
                        &mut self.final_obs[r],
                        &mut self.rewards[i],
                        &mut self.terminated[i],
                        &mut self.truncated[i],
                        &mut self.infos[i],
                        &mut self.final_returns[i],
                        &mut self.final_lengths[i],
                    ),
                )?;
            }
            Ok(ended)
        }?;
        self.episodes += ended;
        Ok(ended)
    }

    /// Everything needed to continue these episodes exactly (see [`VecEnvState`]).
    pub fn snapshot(&self) -> VecEnvState {
        VecEnvState {
            id: self.id.clone(),
            envs: self.instances.iter().map(|i| i.env.episode_state()).collect(),
            obs: self.obs.clone(),
            ep_returns: self.instances.iter().map(|i| i.ep_return).collect(),
            ep_lengths: self.instances.iter().map(|i| i.ep_length).collect(),
            episodes: self.episodes,
            pending_reset: if self.instances.iter().any(|i| i.pending_reset) {
                self.instances.iter().map(|i| i.pending_reset).collect()
            } else {
                Vec::new()
            },
        }
    }

    /// Continue from a [`VecEnv::snapshot`] of a `VecEnv` with the same id, kwargs and number of
    /// instances. The step outputs (rewards, flags, final observations) start cleared, as after
    /// a reset. A snapshot that does not fit is an [`EnvError::Checkpoint`].
    pub fn restore(&mut self, s: &VecEnvState) -> Result<(), EnvError> {
        let k = self.instances.len();
        let bad = |msg: String| EnvError::Checkpoint { what: format!("VecEnv snapshot of {}", self.id), msg };
        if s.id != self.id || s.envs.len() != k || s.obs.len() != k * self.obs_dim {
            return Err(bad(format!(
                "snapshot of {} x {} (obs {}) does not fit {} x {} (obs {})",
                s.envs.len(),
                s.id,
                s.obs.len(),
                k,
                self.id,
                k * self.obs_dim
            )));
        }
        if s.ep_returns.len() != k
            || s.ep_lengths.len() != k
            || !(s.pending_reset.is_empty() || s.pending_reset.len() == k)
        {
            return Err(bad(format!(
                "snapshot has {} returns and {} lengths for {k} envs",
                s.ep_returns.len(),
                s.ep_lengths.len()
            )));
        }
        for (i, inst) in self.instances.iter_mut().enumerate() {
            inst.env.restore_episode_state(&s.envs[i]).map_err(|e| match e {
                EnvError::Checkpoint { what, msg } => {
                    EnvError::Checkpoint { what: format!("instance {i} {what}"), msg }
                }
                e => e,
            })?;
            inst.ep_return = s.ep_returns[i];
            inst.ep_length = s.ep_lengths[i];
            inst.pending_reset = s.pending_reset.get(i).copied().unwrap_or(false);
        }
        self.obs.copy_from_slice(&s.obs);
        self.final_obs.copy_from_slice(&s.obs);
        self.rewards.fill(0.0);
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.infos.iter_mut().for_each(|i| *i = Info::default());
        self.final_returns.fill(0.0);
        self.final_lengths.fill(0);
        self.episodes = s.episodes;
        self.was_reset = true;
        Ok(())
    }

    /// The env id of every instance.
    pub fn id(&self) -> &str {
        &self.id
    }
    /// Number of instances K.
    pub fn num_envs(&self) -> usize {
        self.instances.len()
    }
    /// Dimension of one instance's observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    /// Dimension of one instance's action.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }
    /// One instance's action space (the same for all).
    pub fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }
    /// One instance's observation space (the same for all).
    pub fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }
    /// Control timestep of one instance.
    pub fn dt(&self) -> f64 {
        self.instances[0].env.dt()
    }
    /// Worker threads that step the instances (1 means they are stepped on the calling thread).
    pub fn threads(&self) -> usize {
        match &self.pool {
            Pool::Global => rayon::current_num_threads(),
            Pool::Shared(p) => p.current_num_threads(),
        }
    }

    /// Current observations, K x obs_dim row-major: what the policy acts on next (after an
    /// automatic reset, the new episode's first observation).
    pub fn obs(&self) -> &[f64] {
        &self.obs
    }
    /// Instance `i`'s row of [`VecEnv::obs`].
    pub fn obs_row(&self, i: usize) -> &[f64] {
        &self.obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
    /// Next observations of the last step's transitions, K x obs_dim row-major: for an instance
    /// whose episode ended, the ended episode's last observation (Gymnasium's `final_obs`, SB3's
    /// `terminal_observation`); otherwise equal to its row of [`VecEnv::obs`].
    pub fn final_obs(&self) -> &[f64] {
        &self.final_obs
    }
    /// Instance `i`'s row of [`VecEnv::final_obs`].
    pub fn final_obs_row(&self, i: usize) -> &[f64] {
        &self.final_obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
    /// Rewards of the last step.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }
    /// Whether the last step terminated each instance's episode (an MDP terminal state: do not
    /// bootstrap).
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }
    /// Whether the last step truncated each instance's episode (the time limit: bootstrap from
    /// [`VecEnv::final_obs`]).
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }
    /// Whether instance `i`'s episode ended (terminated or truncated) in the last step.
    pub fn done(&self, i: usize) -> bool {
        self.terminated[i] || self.truncated[i]
    }
    /// Infos of the last step (for an ended episode, the info of its last step; after
    /// [`VecEnv::reset`], the reset infos). The infos of automatic resets are not kept.
    pub fn infos(&self) -> &[Info] {
        &self.infos
    }
    /// For each instance whose episode ended in the last step, that episode's undiscounted
    /// return (Gymnasium's `RecordEpisodeStatistics` `r`); 0 for the others.
    pub fn final_returns(&self) -> &[f64] {
        &self.final_returns
    }
    /// For each instance whose episode ended in the last step, that episode's length in steps; 0
    /// for the others.
    pub fn final_lengths(&self) -> &[usize] {
        &self.final_lengths
    }
    /// Episodes finished (by termination or truncation, i.e. automatic resets) since construction.
    pub fn episodes(&self) -> usize {
        self.episodes
    }
    /// Instance `i`, read-only (its state, model, step counter).
    pub fn env(&self, i: usize) -> &dyn Env {
        &*self.instances[i].env
    }
}

type StepItem<'a> = (
    &'a mut Instance,
    &'a [f64],
    &'a mut [f64],
    &'a mut [f64],
    &'a mut f64,
    &'a mut bool,
    &'a mut bool,
    &'a mut Info,
    &'a mut f64,
    &'a mut usize,
);

/// Whether to go through the pool: not for one instance or one thread (saves the hand-off).
fn parallel(pool: &Pool, k: usize) -> bool {
    k > 1
        && match pool {
            Pool::Global => rayon::current_num_threads() > 1,
            Pool::Shared(p) => p.current_num_threads() > 1,
        }
}

/// Reset instance `i` (seed `seed + i`) into its rows of the batch buffers.
fn reset_one(
    i: usize,
    seed: Option<u64>,
    (inst, obs, final_obs, info): (&mut Instance, &mut [f64], &mut [f64], &mut Info),
) {
    let (o, inf) = inst.env.reset(seed.map(|s| s.wrapping_add(i as u64)));
    copy_obs(obs, &o, &*inst.env);
    final_obs.copy_from_slice(obs);
    *info = inf;
    inst.ep_return = 0.0;
    inst.ep_length = 0;
    inst.pending_reset = false;
}

/// Step one instance into its rows of the batch buffers, resetting it as `mode` says when its
/// episode ended. Returns 1 if its episode ended in this step, else 0.
fn step_one(
    mode: Autoreset,
    (inst, action, obs, final_obs, reward, terminated, truncated, info, final_return, final_length): StepItem<'_>,
) -> Result<usize, EnvError> {
    if inst.pending_reset {
        // Next-step autoreset: this step is the reset; the action is not applied.
        let (o, inf) = inst.env.reset(None);
        copy_obs(obs, &o, &*inst.env);
        final_obs.copy_from_slice(obs);
        (*reward, *terminated, *truncated, *info) = (0.0, false, false, inf);
        (*final_return, *final_length) = (0.0, 0);
        inst.pending_reset = false;
        return Ok(0);
    }
    let s = inst.env.step_into(action, &mut inst.obs)?;
    *reward = s.reward;
    *terminated = s.terminated;
    *truncated = s.truncated;
    *info = s.info;
    inst.ep_return += s.reward;
    inst.ep_length += 1;
    copy_obs(final_obs, &inst.obs, &*inst.env);
    if s.terminated || s.truncated {
        *final_return = inst.ep_return;
        *final_length = inst.ep_length;
        inst.ep_return = 0.0;
        inst.ep_length = 0;
        match mode {
            Autoreset::SameStep => {
                let (o, _) = inst.env.reset(None);
                copy_obs(obs, &o, &*inst.env);
            }
            Autoreset::NextStep => {
                obs.copy_from_slice(final_obs);
                inst.pending_reset = true;
            }
        }
        Ok(1)
    } else {
        *final_return = 0.0;
        *final_length = 0;
        obs.copy_from_slice(final_obs);
        Ok(0)
    }
}

fn copy_obs(dst: &mut [f64], src: &[f64], env: &dyn Env) {
    assert_eq!(src.len(), dst.len(), "{}: observation has {} elements, its space {}", env.id(), src.len(), dst.len());
    dst.copy_from_slice(src);
}
