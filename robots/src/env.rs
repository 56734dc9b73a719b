//! The Gymnasium-style env API shared by every task.

use std::collections::BTreeMap;

/// A box of per-coordinate bounds (Gymnasium's `Box` space).
#[derive(Debug, Clone, PartialEq)]
pub struct BoxSpace {
    pub low: Vec<f64>,
    pub high: Vec<f64>,
}

impl BoxSpace {
    pub fn unbounded(n: usize) -> Self {
        BoxSpace { low: vec![f64::NEG_INFINITY; n], high: vec![f64::INFINITY; n] }
    }
    pub fn dim(&self) -> usize {
        self.low.len()
    }
}

/// Extra per-step values (Gymnasium's `info` dict): named numbers and the instability flag.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Info {
    pub values: BTreeMap<&'static str, f64>,
    /// Set when the simulation became unstable (non-finite or unphysically large state): the
    /// episode is terminated and the state rolled back to the last finite one.
    pub unstable: bool,
}

impl Info {
    pub fn get(&self, key: &str) -> Option<f64> {
        self.values.get(key).copied()
    }
    pub fn set(&mut self, key: &'static str, v: f64) {
        self.values.insert(key, v);
    }
}

/// The result of one env step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub obs: Vec<f64>,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub info: Info,
}

/// What went wrong in an env call or construction.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error("unknown env id '{0}' (see `rl envs`)")]
    UnknownEnv(String),
    #[error("{env}: keyword parameter '{key}': {msg}")]
    Kwarg { env: String, key: String, msg: String },
    #[error("action has {got} elements, the action space has {want}")]
    ActionLength { got: usize, want: usize },
    #[error("action element {index} is {value} (not a finite number)")]
    ActionNotFinite { index: usize, value: f64 },
    #[error(transparent)]
    Sim(#[from] sim::SimError),
}

/// The episode in progress of one env, as a checkpoint stores it ([`Env::episode_state`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeState {
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    pub elapsed_steps: usize,
    pub rng: RngState,
    /// Body positions `xpos` and mass centres `xipos` (flat, 3 per body) as the last step left
    /// them: from its last Runge-Kutta stage, not the final state (Ant's and Humanoid's rewards
    /// read them as the "before" position of the next step).
    pub xpos: Vec<f64>,
    pub xipos: Vec<f64>,
}

/// A ChaCha8 generator's position: seed, stream and word position (a decimal string: it is a
/// 128-bit number, which JSON readers need not hold exactly).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RngState {
    pub seed: [u8; 32],
    pub stream: u64,
    pub word_pos: String,
}

impl RngState {
    pub fn of(rng: &rand_chacha::ChaCha8Rng) -> Self {
        RngState { seed: rng.get_seed(), stream: rng.get_stream(), word_pos: rng.get_word_pos().to_string() }
    }

    /// The generator at this position; an error names a malformed word position.
    pub fn to_rng(&self) -> Result<rand_chacha::ChaCha8Rng, String> {
        use rand::SeedableRng;
        let pos: u128 = self.word_pos.parse().map_err(|e| format!("rng word_pos {:?}: {e}", self.word_pos))?;
        let mut rng = rand_chacha::ChaCha8Rng::from_seed(self.seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(pos);
        Ok(rng)
    }
}

/// A Gymnasium-compatible environment (the unwrapped env plus the TimeLimit wrapper).
pub trait Env: Send {
    /// Registered id, e.g. `Hopper-v4`.
    fn id(&self) -> &str;
    fn model(&self) -> &sim::Model;
    fn data(&self) -> &sim::Data;
    fn observation_space(&self) -> BoxSpace;
    fn action_space(&self) -> BoxSpace;
    fn obs_dim(&self) -> usize {
        self.observation_space().dim()
    }
    fn action_dim(&self) -> usize {
        self.action_space().dim()
    }
    /// Control timestep (timestep * frame_skip).
    fn dt(&self) -> f64;
    /// TimeLimit's episode length.
    fn max_episode_steps(&self) -> usize {
        1000
    }
    /// Start a new episode; `seed` reseeds the reset-noise generator.
    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info);
    /// Apply `action` for one control step.
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError>;
    /// Observation of the current state.
    fn obs(&self) -> Vec<f64>;
    /// Reward, termination and info of a step that went from `prev_qpos` to the current state
    /// under `action` (the reward and health terms of Gymnasium's `step`, as functions of state).
    fn evaluate(&self, prev_qpos: &[f64], action: &[f64]) -> (f64, bool, Info);
    /// TimeLimit's truncation flag for the current step count.
    fn truncated(&self) -> bool;
    /// Whether `obs()` is a function of (qpos, qvel) alone. False where the observation holds
    /// quantities MuJoCo leaves from inside the last step (contact forces `cfrc_ext` from the last
    /// Runge-Kutta stage, stale after `set_state` and zero after a reset, as in Gymnasium).
    fn obs_is_state_function(&self) -> bool {
        true
    }
    /// Whether `evaluate` reproduces the step's reward from (prev_qpos, current state). False where
    /// the reward reads positions MuJoCo evaluates at the last Runge-Kutta stage (Ant's torso
    /// `xpos`, Humanoid's mass centre from `xipos`), which differ from the final state's.
    fn reward_is_state_function(&self) -> bool {
        true
    }
    /// (qpos, qvel) in MuJoCo's convention.
    fn state(&self) -> (Vec<f64>, Vec<f64>) {
        (self.data().qpos.clone(), self.data().qvel.clone())
    }
    /// Set (qpos, qvel) as the unwrapped Gymnasium env's `set_state` does (the step counter is kept).
    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<(), EnvError>;
    /// Steps taken in the current episode.
    fn elapsed_steps(&self) -> usize;
    /// What a training checkpoint needs to continue the episode in progress exactly: the state,
    /// the step counter and the reset-noise generator. (The current observation is the caller's
    /// to keep: where it holds quantities from inside the last step, it cannot be rebuilt.)
    fn episode_state(&self) -> EpisodeState;
    /// Continue from an [`EpisodeState`] of an env with the same id and parameters.
    fn restore_episode_state(&mut self, state: &EpisodeState) -> Result<(), EnvError>;
    /// A copy of this env (same parameters and state) sharing the compiled model, for building
    /// many instances cheaply: a vectorised env keeps one model in memory and cache.
    fn clone_box(&self) -> Box<dyn Env>;
}

/// Check an action's length and finiteness.
pub fn check_action(action: &[f64], want: usize) -> Result<(), EnvError> {
    if action.len() != want {
        return Err(EnvError::ActionLength { got: action.len(), want });
    }
    if let Some((index, &value)) = action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
        return Err(EnvError::ActionNotFinite { index, value });
    }
    Ok(())
}
