//! Gymnasium's planar walkers, Hopper and Walker2d: their env files are the same lines but for
//! the model, the health check and the keyword parameters that check reads, so their task is
//! written here once, [`Walker`], over what each file defines ([`WalkerDef`]).
//!
//! | obs        | qpos[1..] (or qpos), then clip(qvel, -10, 10)                                |
//! | reward     | healthy_reward + forward_reward_weight * dx/dt - ctrl_cost_weight * |a|^2, x = qpos[0] |
//! | terminated | not healthy and terminate_when_unhealthy                                      |
//! | reset      | qpos0 + U(-s, s), U(-s, s) velocities, s = reset_noise_scale                  |
//! | info       | x_position, x_velocity; v5 also z_distance_from_origin and the reward terms, and x_position, z_distance_from_origin from reset |
//!
//! v4 pays the healthy reward on every step while `terminate_when_unhealthy` (its known bug); v5
//! only when healthy.

use crate::assets::load_model;
use crate::env::{EnvError, Info, ObsBlock};
use crate::gym::{self, Version};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::task::Task;
use serde_json::{Map, Value};

/// What a planar walker's file defines: its keyword parameters (the shared ones,
/// [`WalkerParams`], and those of its health check), how they are read, and the health check.
pub trait WalkerDef: Clone + Send + 'static {
    /// The parameters from the keyword parameters (`k` is finished by the caller), with the
    /// robot asset and the `xml_file` to load.
    fn read(version: Version, k: &mut Kwargs) -> Result<(Self, &'static str, Option<String>), EnvError>;
    /// The keyword parameters every walker takes.
    fn walker(&self) -> &WalkerParams;
    fn is_healthy(&self, sim: &MujocoEnv) -> bool;
}

/// The keyword parameters every walker takes, with Gymnasium's defaults (the same in Hopper's
/// and Walker2d's files, v4 and v5; v4 fixes `frame_skip` at 4).
#[derive(Debug, Clone)]
pub struct WalkerParams {
    pub frame_skip: usize,
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub healthy_reward: f64,
    pub terminate_when_unhealthy: bool,
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
}

impl Default for WalkerParams {
    fn default() -> Self {
        WalkerParams {
            frame_skip: 4,
            forward_reward_weight: 1.0,
            ctrl_cost_weight: 1e-3,
            healthy_reward: 1.0,
            terminate_when_unhealthy: true,
            reset_noise_scale: 5e-3,
            exclude_current_positions_from_observation: true,
        }
    }
}

impl WalkerParams {
    /// The shared keys (and v5's model options), defaults `d`. Returns them with `xml_file`.
    pub fn read(version: Version, k: &mut Kwargs, d: &WalkerParams) -> Result<(Self, Option<String>), EnvError> {
        let (xml, frame_skip) = k.model_options(version, d.frame_skip)?;
        let p = WalkerParams {
            frame_skip,
            forward_reward_weight: k.f64("forward_reward_weight", d.forward_reward_weight)?,
            ctrl_cost_weight: k.f64("ctrl_cost_weight", d.ctrl_cost_weight)?,
            healthy_reward: k.f64("healthy_reward", d.healthy_reward)?,
            terminate_when_unhealthy: k.bool("terminate_when_unhealthy", d.terminate_when_unhealthy)?,
            reset_noise_scale: k.noise_scale("reset_noise_scale", d.reset_noise_scale)?,
            exclude_current_positions_from_observation: k
                .bool("exclude_current_positions_from_observation", d.exclude_current_positions_from_observation)?,
        };
        Ok((p, xml))
    }
}

/// A planar walker task of one version.
#[derive(Clone)]
pub struct Walker<P: WalkerDef> {
    id: &'static str,
    version: Version,
    p: P,
}

impl<P: WalkerDef> Walker<P> {
    pub fn params(&self) -> &P {
        &self.p
    }

    /// Leading qpos entries left out of the observation (x).
    fn skipped(&self) -> usize {
        usize::from(self.p.walker().exclude_current_positions_from_observation)
    }

    /// `x_position` and (v5) `z_distance_from_origin` (qpos[1] from its initial value).
    fn set_state_info(&self, sim: &MujocoEnv, info: &mut Info) {
        info.set("x_position", sim.data.qpos[0]);
        if self.version == Version::V5 {
            info.set("z_distance_from_origin", sim.data.qpos[1] - sim.init_qpos[1]);
        }
    }
}

impl<P: WalkerDef> Task for Walker<P> {
    /// x = qpos[0].
    type Before = f64;

    fn from_kwargs(
        id: &'static str,
        version: Version,
        kwargs: &Map<String, Value>,
    ) -> Result<(Self, MujocoEnv), EnvError> {
        let mut k = Kwargs::new(id, kwargs);
        let (p, robot, xml) = P::read(version, &mut k)?;
        let engine = k.engine_and_finish()?;
        let sim = MujocoEnv::new(load_model(id, robot, xml.as_deref())?, p.walker().frame_skip, engine)?;
        Ok((Walker { id, version, p }, sim))
    }

    fn id(&self) -> &str {
        self.id
    }

    fn obs_blocks(&self, sim: &MujocoEnv) -> Vec<ObsBlock> {
        gym::one_block(sim.model.nq + sim.model.nv - self.skipped())
    }

    fn write_obs(&self, sim: &MujocoEnv, o: &mut Vec<f64>) {
        gym::write_qpos_qvel(sim, self.skipped(), 10.0, o);
    }

    fn reset(&mut self, sim: &mut MujocoEnv, seed: Option<u64>) -> Info {
        sim.reset_model(seed, self.p.walker().reset_noise_scale, VelocityNoise::Uniform);
        let mut info = Info::default();
        if self.version == Version::V5 {
            self.set_state_info(sim, &mut info);
        }
        info
    }

    fn before_from_qpos(&self, _sim: &MujocoEnv, qpos: &[f64]) -> f64 {
        qpos[0]
    }

    fn reward(&self, sim: &MujocoEnv, x_before: f64, action: &[f64]) -> (f64, bool, Info) {
        let t = self.p.walker();
        let healthy = self.p.is_healthy(sim);
        let x_velocity = (sim.data.qpos[0] - x_before) / sim.dt();
        let forward_reward = t.forward_reward_weight * x_velocity;
        let healthy_reward = gym::healthy_reward(self.version, healthy, t.terminate_when_unhealthy, t.healthy_reward);
        let ctrl_cost = gym::ctrl_cost(t.ctrl_cost_weight, action);
        let reward = forward_reward + healthy_reward - ctrl_cost;
        let terminated = !healthy && t.terminate_when_unhealthy;
        let mut info = Info::default();
        self.set_state_info(sim, &mut info);
        info.set("x_velocity", x_velocity);
        if self.version == Version::V5 {
            info.set("reward_forward", forward_reward);
            info.set("reward_ctrl", -ctrl_cost);
            info.set("reward_survive", healthy_reward);
        }
        (reward, terminated, info)
    }
}
