//! HalfCheetah-v4 and HalfCheetah-v5, as Gymnasium 1.4.0's `half_cheetah_v4.py` /
//! `half_cheetah_v5.py` define them.
//!
//! A planar cat-like robot (torso with head, back leg bthigh/bshin/bfoot, front leg
//! fthigh/fshin/ffoot) moving on root joints rootx (slide), rootz (slide) and rooty (hinge). The
//! leg hinges have joint springs (stiffness, springref 0), damping and armature; the integrator is
//! Euler (timestep 0.01) with MuJoCo's implicit joint damping.
//!
//! | obs (17, or 18 with positions) | qpos[1..] (or qpos), then qvel (unclipped)                  |
//! | action (6)                     | torques on bthigh, bshin, bfoot, fthigh, fshin, ffoot, in [-1, 1], gears 120 90 60 120 60 30 |
//! | reward                         | forward_reward_weight * dx/dt - ctrl_cost_weight * |a|^2, x = qpos[0] |
//! | terminated                     | never (episodes end by TimeLimit at 1000 steps)              |
//! | reset                          | qpos0 + U(-s, s), qvel s * N(0, 1) (Gaussian), s = reset_noise_scale |
//!
//! v4 and v5 compute the same reward and observation. v4's `info` names the forward term
//! `reward_run` and its reset `info` is empty; v5 names it `reward_forward`, returns `x_position`
//! from reset, and takes `xml_file`, `frame_skip` and `default_camera_config`.

use crate::assets::load_model;
use crate::env::{EnvError, Info, ObsBlock};
use crate::gym::{self, Version};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::task::Task;
use serde_json::{Map, Value};

/// Keyword parameters and their defaults (identical in v4 and v5).
#[derive(Debug, Clone)]
pub struct HalfCheetahParams {
    pub frame_skip: usize,
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
}

impl Default for HalfCheetahParams {
    fn default() -> Self {
        HalfCheetahParams {
            frame_skip: 5,
            forward_reward_weight: 1.0,
            ctrl_cost_weight: 0.1,
            reset_noise_scale: 0.1,
            exclude_current_positions_from_observation: true,
        }
    }
}

/// The HalfCheetah task.
#[derive(Clone)]
pub struct HalfCheetah {
    id: &'static str,
    version: Version,
    p: HalfCheetahParams,
}

impl HalfCheetah {
    pub fn params(&self) -> &HalfCheetahParams {
        &self.p
    }

    /// Leading qpos entries left out of the observation (x).
    fn skipped(&self) -> usize {
        usize::from(self.p.exclude_current_positions_from_observation)
    }
}

impl Task for HalfCheetah {
    /// x = qpos[0].
    type Before = f64;

    fn from_kwargs(
        id: &'static str,
        version: Version,
        kwargs: &Map<String, Value>,
    ) -> Result<(Self, MujocoEnv), EnvError> {
        let d = HalfCheetahParams::default();
        let mut k = Kwargs::new(id, kwargs);
        let (xml, frame_skip) = k.model_options(version, d.frame_skip)?;
        let p = HalfCheetahParams {
            frame_skip,
            forward_reward_weight: k.f64("forward_reward_weight", d.forward_reward_weight)?,
            ctrl_cost_weight: k.f64("ctrl_cost_weight", d.ctrl_cost_weight)?,
            reset_noise_scale: k.noise_scale("reset_noise_scale", d.reset_noise_scale)?,
            exclude_current_positions_from_observation: k
                .bool("exclude_current_positions_from_observation", d.exclude_current_positions_from_observation)?,
        };
        let engine = k.engine_and_finish()?;
        let sim = MujocoEnv::new(load_model(id, "half_cheetah", xml.as_deref())?, frame_skip, engine)?;
        Ok((HalfCheetah { id, version, p }, sim))
    }

    fn id(&self) -> &str {
        self.id
    }

    fn obs_blocks(&self, sim: &MujocoEnv) -> Vec<ObsBlock> {
        gym::one_block(sim.model.nq + sim.model.nv - self.skipped())
    }

    fn write_obs(&self, sim: &MujocoEnv, o: &mut Vec<f64>) {
        gym::write_qpos_qvel(sim, self.skipped(), f64::INFINITY, o);
    }

    fn reset(&mut self, sim: &mut MujocoEnv, seed: Option<u64>) -> Info {
        // Gaussian velocity noise: init_qvel + s * standard_normal(nv).
        sim.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Normal);
        let mut info = Info::default();
        if self.version == Version::V5 {
            info.set("x_position", sim.data.qpos[0]);
        }
        info
    }

    fn before_from_qpos(&self, _sim: &MujocoEnv, qpos: &[f64]) -> f64 {
        qpos[0]
    }

    fn reward(&self, sim: &MujocoEnv, x_before: f64, action: &[f64]) -> (f64, bool, Info) {
        let x_position = sim.data.qpos[0];
        let x_velocity = (x_position - x_before) / sim.dt();
        let forward_reward = self.p.forward_reward_weight * x_velocity;
        let ctrl_cost = gym::ctrl_cost(self.p.ctrl_cost_weight, action);
        let reward = forward_reward - ctrl_cost;
        let mut info = Info::default();
        info.set("x_position", x_position);
        info.set("x_velocity", x_velocity);
        info.set("reward_ctrl", -ctrl_cost);
        match self.version {
            Version::V4 => info.set("reward_run", forward_reward),
            Version::V5 => info.set("reward_forward", forward_reward),
        }
        (reward, false, info)
    }
}
