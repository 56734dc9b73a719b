//! The Gymnasium-style env API shared by every task.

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
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Info {
    pub values: InfoValues,
    /// Set when the simulation became unstable (non-finite or unphysically large state): the
    /// episode is terminated and the state rolled back to the last finite one.
    pub unstable: bool,
}

impl Info {
    pub fn get(&self, key: &str) -> Option<f64> {
        self.values.get(key)
    }
    pub fn set(&mut self, key: &'static str, v: f64) {
        self.values.set(key, v);
    }
}

/// Most named values an [`Info`] holds (Humanoid's step sets the most).
pub const INFO_CAPACITY: usize = 24;

/// A small map from names to numbers kept inline, sorted by name: a step fills one without
/// touching the heap, and a vectorised env overwrites its per-instance infos in place (a map on
/// the heap would be allocated on one worker thread and freed on another every step).
#[derive(Clone, Copy)]
pub struct InfoValues {
    entries: [(&'static str, f64); INFO_CAPACITY],
    len: usize,
}

impl Default for InfoValues {
    fn default() -> Self {
        InfoValues { entries: [("", 0.0); INFO_CAPACITY], len: 0 }
    }
}

impl std::fmt::Debug for InfoValues {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_map().entries(self.iter()).finish()
    }
}

impl PartialEq for InfoValues {
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len && self.iter().zip(other.iter()).all(|(a, b)| a == b)
    }
}

impl InfoValues {
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Where `key` is (Ok) or would be inserted (Err) in the sorted entries.
    fn find(&self, key: &str) -> Result<usize, usize> {
        self.entries[..self.len].binary_search_by(|(k, _)| (*k).cmp(key))
    }
    pub fn get(&self, key: &str) -> Option<f64> {
        self.find(key).ok().map(|i| self.entries[i].1)
    }
    /// Insert or overwrite `key`.
    ///
    /// # Panics
    /// When a new key would exceed [`INFO_CAPACITY`] (a task defining more values than the
    /// capacity allows: raise it).
    pub fn set(&mut self, key: &'static str, v: f64) {
        match self.find(key) {
            Ok(i) => self.entries[i].1 = v,
            Err(i) => {
                assert!(self.len < INFO_CAPACITY, "info holds {INFO_CAPACITY} values already, cannot add '{key}'");
                self.entries.copy_within(i..self.len, i + 1);
                self.entries[i] = (key, v);
                self.len += 1;
            }
        }
    }
    /// (name, value) pairs in name order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        self.entries[..self.len].iter().copied()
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

/// A step's result but the observation, which [`Env::step_into`] writes into the caller's buffer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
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
    /// A checkpoint's saved state that cannot be restored: malformed, or saved from an env of
    /// another id, parameters or instance count. `what` names the part (`rng`, `episode state of
    /// Hopper-v4`, `VecEnv snapshot of Hopper-v4`, ...).
    #[error("checkpoint {what}: {msg}")]
    Checkpoint { what: String, msg: String },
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
    /// The solver's warm start (MuJoCo's qacc_warmstart; PGS models' next step depends on it).
    /// Absent in checkpoints written before it was kept: zeros, as after a reset.
    #[serde(default)]
    pub qacc_warmstart: Vec<f64>,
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

    /// The generator at this position; an [`EnvError::Checkpoint`] names a malformed word
    /// position.
    pub fn to_rng(&self) -> Result<rand_chacha::ChaCha8Rng, EnvError> {
        use rand::SeedableRng;
        let pos: u128 = self.word_pos.parse().map_err(|e| EnvError::Checkpoint {
            what: "rng".into(),
            msg: format!("word_pos {:?}: {e}", self.word_pos),
        })?;
        let mut rng = rand_chacha::ChaCha8Rng::from_seed(self.seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(pos);
        Ok(rng)
    }
}

/// One part of an observation vector (`qpos`, `qvel`, `cinert`, `cfrc_ext`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObsBlock {
    pub name: &'static str,
    pub len: usize,
    /// Whether the part is a function of (qpos, qvel) alone; false for what MuJoCo's data holds
    /// from inside the last step: the last substep's kinematics (cinert, cvel), the actuator
    /// forces of the last control (qfrc_actuator), the last stage's contact forces (cfrc_ext).
    pub state_function: bool,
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
    /// Apply `action` for one control step, the new observation written into `obs` (cleared
    /// first): no heap allocation once `obs` has room for `obs_dim` numbers, so a vectorised env
    /// steps without touching the allocator.
    fn step_into(&mut self, action: &[f64], obs: &mut Vec<f64>) -> Result<StepOutcome, EnvError>;
    /// Apply `action` for one control step.
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let mut obs = Vec::with_capacity(self.obs_dim());
        let StepOutcome { reward, terminated, truncated, info } = self.step_into(action, &mut obs)?;
        Ok(Step { obs, reward, terminated, truncated, info })
    }
    /// Observation of the current state into `out` (cleared first).
    fn write_obs(&self, out: &mut Vec<f64>);
    /// Observation of the current state.
    fn obs(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.obs_dim());
        self.write_obs(&mut out);
        out
    }
    /// Reward, termination and info of a step that went from `prev_qpos` to the current state
    /// under `action` (the reward and health terms of Gymnasium's `step`, as functions of state).
    fn evaluate(&self, prev_qpos: &[f64], action: &[f64]) -> (f64, bool, Info);
    /// TimeLimit's truncation flag for the current step count.
    fn truncated(&self) -> bool;
    /// Whether `obs()` is a function of (qpos, qvel) alone. False where the observation holds
    /// quantities MuJoCo leaves from inside the last step (contact forces `cfrc_ext` from the last
    /// Runge-Kutta stage, stale after `set_state` and zero after a reset, as in Gymnasium).
    fn obs_is_state_function(&self) -> bool {
        self.obs_blocks().iter().all(|b| b.state_function)
    }
    /// The observation's parts in order, as Gymnasium's env file concatenates them.
    fn obs_blocks(&self) -> Vec<ObsBlock> {
        vec![ObsBlock { name: "obs", len: self.obs_dim(), state_function: true }]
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn info_values_keep_name_order_and_overwrite() {
        let mut v = InfoValues::default();
        assert!(v.is_empty());
        for (k, x) in [("x_velocity", 1.0), ("reward_ctrl", -2.0), ("x_position", 3.0), ("reward_ctrl", -4.0)] {
            v.set(k, x);
        }
        assert_eq!(v.len(), 3);
        assert_eq!(v.iter().collect::<Vec<_>>(), [("reward_ctrl", -4.0), ("x_position", 3.0), ("x_velocity", 1.0)]);
        assert_eq!(v.get("x_position"), Some(3.0));
        assert_eq!(v.get("z"), None);
        let mut w = InfoValues::default();
        w.set("x_velocity", 1.0);
        w.set("x_position", 3.0);
        w.set("reward_ctrl", -4.0);
        assert_eq!(v, w, "equality does not depend on insertion order");
        w.set("reward_ctrl", 0.0);
        assert_ne!(v, w);
    }

    #[test]
    fn a_malformed_rng_position_is_a_checkpoint_error() {
        use rand::SeedableRng;
        let mut s = RngState::of(&rand_chacha::ChaCha8Rng::seed_from_u64(3));
        assert!(s.to_rng().is_ok());
        s.word_pos = "12x".into();
        let e = s.to_rng().unwrap_err();
        assert!(matches!(e, EnvError::Checkpoint { ref what, .. } if what == "rng"), "{e}");
        assert!(e.to_string().starts_with("checkpoint rng: word_pos \"12x\""), "{e}");
    }

    #[test]
    #[should_panic(expected = "cannot add")]
    fn info_values_refuse_to_exceed_their_capacity() {
        const NAMES: [&str; INFO_CAPACITY + 1] = [
            "a", "b", "c", "d", "e", "f", "g", "h", "i", "j", "k", "l", "m", "n", "o", "p", "q", "r", "s", "t", "u",
            "v", "w", "x", "y",
        ];
        let mut v = InfoValues::default();
        for n in NAMES {
            v.set(n, 0.0);
        }
    }
}
