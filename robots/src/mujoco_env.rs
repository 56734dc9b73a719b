//! What every MuJoCo task shares (Gymnasium's `MujocoEnv` plus `TimeLimit`): a model and its
//! state, `frame_skip` physics steps per action, state setting, uniform reset noise from a seeded
//! generator, the episode step counter, and the instability guard.

use crate::env::{check_action, BoxSpace, EnvError, EpisodeState, RngState};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::{Data, Engine, EngineOptions, Model};
use std::sync::Arc;

/// A state coordinate beyond these magnitudes means the integration blew up (no robot here
/// moves a kilometre or spins at 10^5 rad/s); MuJoCo itself gives up at 1e10.
pub const MAX_ABS_QPOS: f64 = 1e6;
pub const MAX_ABS_QVEL: f64 = 1e5;

/// How a task's reset draws the initial velocity noise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VelocityNoise {
    /// U(-scale, scale), like the positions.
    Uniform,
    /// scale * N(0, 1).
    Normal,
}

/// Model, state and bookkeeping of one task instance. Cloning shares the model.
#[derive(Clone)]
pub struct MujocoEnv {
    pub model: Arc<Model>,
    pub data: Data,
    /// What steps `data` (the `physics` keyword parameter).
    pub engine: Engine,
    pub frame_skip: usize,
    /// Gymnasium's `init_qpos` / `init_qvel`: the model's reference state.
    pub init_qpos: Vec<f64>,
    pub init_qvel: Vec<f64>,
    pub max_episode_steps: usize,
    rng: ChaCha8Rng,
    elapsed: usize,
    saved_qpos: Vec<f64>,
    saved_qvel: Vec<f64>,
}

impl MujocoEnv {
    /// An env of `model` stepped by the engine `engine` says (an error if that engine cannot
    /// step the model).
    pub fn new(model: Arc<Model>, frame_skip: usize, engine: EngineOptions) -> Result<Self, EnvError> {
        let mut data = Data::new(&model);
        let mut engine = Engine::new(&model, engine)?;
        let (q0, v0) = (model.qpos0.clone(), vec![0.0; model.nv]);
        engine.set_state(&model, &mut data, &q0, &v0)?;
        Ok(MujocoEnv {
            engine,
            init_qpos: model.qpos0.clone(),
            init_qvel: vec![0.0; model.nv],
            saved_qpos: model.qpos0.clone(),
            saved_qvel: vec![0.0; model.nv],
            model,
            data,
            frame_skip,
            max_episode_steps: 1000,
            rng: ChaCha8Rng::from_os_rng(),
            elapsed: 0,
        })
    }

    /// Gymnasium's action space: the actuators' ctrlrange (see [`actuator_space`]).
    pub fn action_space(&self) -> BoxSpace {
        actuator_space(&self.model)
    }

    pub fn dt(&self) -> f64 {
        self.model.opt.timestep * self.frame_skip as f64
    }

    /// Reseed (when given) and restart the episode counter.
    pub fn begin_reset(&mut self, seed: Option<u64>) {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        self.elapsed = 0;
        // The engine forgets its earlier steps in the set_state every reset ends with.
        // mj_resetData zeroes ctrl (Humanoid's observation shows qfrc_actuator of the reset state)
        // and the solver's warm start (an episode from a seed is the same whatever came before).
        self.data.ctrl.iter_mut().for_each(|c| *c = 0.0);
        self.data.qacc_warmstart.fill(0.0);
    }

    /// Gymnasium's `reset` + `reset_model`: reseed when `seed` is given, restart the episode and set
    /// qpos = init_qpos + U(-scale, scale), qvel = init_qvel + U(-scale, scale) or scale * N(0, 1)
    /// (per task). Returns the state set.
    pub fn reset_model(&mut self, seed: Option<u64>, scale: f64, velocity: VelocityNoise) -> (Vec<f64>, Vec<f64>) {
        self.begin_reset(seed);
        let (nq, nv) = (self.model.nq, self.model.nv);
        let qpos: Vec<f64> = self.uniform(-scale, scale, nq).iter().zip(&self.init_qpos).map(|(n, q)| q + n).collect();
        let noise = match velocity {
            VelocityNoise::Uniform => self.uniform(-scale, scale, nv),
            VelocityNoise::Normal => self.normal(scale, nv),
        };
        let qvel: Vec<f64> = noise.iter().zip(&self.init_qvel).map(|(n, q)| q + n).collect();
        self.set_state(&qpos, &qvel).expect("reset state is finite and sized");
        (qpos, qvel)
    }

    /// `n` samples of U[low, high).
    pub fn uniform(&mut self, low: f64, high: f64, n: usize) -> Vec<f64> {
        (0..n).map(|_| if high > low { self.rng.random_range(low..high) } else { low }).collect()
    }

    /// Standard normal samples (for tasks whose velocity noise is Gaussian).
    pub fn normal(&mut self, scale: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|_| {
                // Box-Muller: two uniforms in (0, 1].
                let u1: f64 = 1.0 - self.rng.random::<f64>();
                let u2: f64 = self.rng.random::<f64>();
                scale * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
            })
            .collect()
    }

    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<(), EnvError> {
        self.engine.set_state(&self.model, &mut self.data, qpos, qvel)?;
        Ok(())
    }

    /// Write the action into ctrl and run `frame_skip` physics steps. Returns false (with the
    /// state rolled back to before the call) if the simulation became unstable.
    pub fn do_simulation(&mut self, action: &[f64]) -> Result<bool, EnvError> {
        check_action(action, self.model.nu())?;
        self.saved_qpos.copy_from_slice(&self.data.qpos);
        self.saved_qvel.copy_from_slice(&self.data.qvel);
        self.data.ctrl.copy_from_slice(action);
        for _ in 0..self.frame_skip {
            self.engine.step(&self.model, &mut self.data);
        }
        self.elapsed += 1;
        let stable = self.data.qpos.iter().all(|x| x.is_finite() && x.abs() < MAX_ABS_QPOS)
            && self.data.qvel.iter().all(|x| x.is_finite() && x.abs() < MAX_ABS_QVEL);
        if !stable {
            let (q, v) = (self.saved_qpos.clone(), self.saved_qvel.clone());
            self.data.qacc_warmstart.fill(0.0);
            self.engine.set_state(&self.model, &mut self.data, &q, &v)?;
        }
        Ok(stable)
    }

    /// `cfrc_ext` of the last step (and the subtree centres it is about), from whichever engine steps
    /// this env (see [`Engine::external_forces`]).
    pub fn external_forces(&self, out: &mut sim::derived::Derived) {
        self.engine.external_forces(&self.model, &self.data, out);
    }

    pub fn elapsed(&self) -> usize {
        self.elapsed
    }

    /// See [`crate::env::Env::episode_state`].
    pub fn episode_state(&self) -> EpisodeState {
        EpisodeState {
            qpos: self.data.qpos.clone(),
            qvel: self.data.qvel.clone(),
            elapsed_steps: self.elapsed,
            rng: RngState::of(&self.rng),
            xpos: self.data.xpos.iter().flat_map(|v| v.iter().copied()).collect(),
            xipos: self.data.xipos.iter().flat_map(|v| v.iter().copied()).collect(),
            qacc_warmstart: self.data.qacc_warmstart.clone(),
        }
    }

    /// See [`crate::env::Env::restore_episode_state`]; an [`EnvError::Checkpoint`] when `s` does
    /// not fit this model or its generator position is malformed.
    pub fn restore_episode_state(&mut self, s: &EpisodeState) -> Result<(), EnvError> {
        let bad = |msg: String| EnvError::Checkpoint { what: "episode state".into(), msg };
        match s.qacc_warmstart.len() {
            0 => self.data.qacc_warmstart.fill(0.0),
            n if n == self.model.nv => self.data.qacc_warmstart.copy_from_slice(&s.qacc_warmstart),
            n => return Err(bad(format!("{n} qacc_warmstart values for {} dofs", self.model.nv))),
        }
        self.set_state(&s.qpos, &s.qvel).map_err(|e| bad(e.to_string()))?;
        let nbody = self.data.xpos.len();
        if s.xpos.len() != 3 * nbody || s.xipos.len() != 3 * nbody {
            return Err(bad(format!("{} xpos / {} xipos coordinates for {nbody} bodies", s.xpos.len(), s.xipos.len())));
        }
        for b in 0..nbody {
            self.data.xpos[b] = nalgebra::Vector3::from_column_slice(&s.xpos[3 * b..3 * b + 3]);
            self.data.xipos[b] = nalgebra::Vector3::from_column_slice(&s.xipos[3 * b..3 * b + 3]);
        }
        self.rng = s.rng.to_rng()?;
        self.elapsed = s.elapsed_steps;
        Ok(())
    }

    /// TimeLimit's truncation flag after a step.
    pub fn truncated(&self) -> bool {
        self.elapsed >= self.max_episode_steps
    }
}

/// The action space of a model: its actuators' ctrlrange (unbounded where not ctrllimited).
pub fn actuator_space(m: &Model) -> BoxSpace {
    let low = m.actuators.iter().map(|a| if a.ctrllimited { a.ctrlrange[0] } else { f64::NEG_INFINITY }).collect();
    let high = m.actuators.iter().map(|a| if a.ctrllimited { a.ctrlrange[1] } else { f64::INFINITY }).collect();
    BoxSpace { low, high }
}
