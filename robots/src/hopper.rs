//! Hopper-v4 and Hopper-v5, as Gymnasium 1.4.0's `hopper_v4.py` / `hopper_v5.py` define them.
//!
//! A planar one-legged robot (torso, thigh, leg, foot) with hinges at hip, knee and ankle, moving
//! on root joints rootx (slide), rootz (slide, ref 1.25: qpos[1] is the torso height) and rooty.
//!
//! | obs (11, or 12 with positions) | qpos[1..] (or qpos), then clip(qvel, -10, 10)            |
//! | action (3)                     | torques on thigh, leg, foot joints, in [-1, 1], gear 200 |
//! | reward                         | healthy_reward + forward_reward_weight * dx/dt - ctrl_cost_weight * |a|^2 |
//! | healthy                        | all of qpos[2..] ++ qvel in (state range), z = qpos[1] in z range, angle = qpos[2] in angle range (open intervals) |
//! | terminated                     | not healthy and terminate_when_unhealthy                 |
//! | reset                          | qpos0 + U(-s, s), U(-s, s) velocities, s = reset_noise_scale |
//!
//! v4 pays the healthy reward on every step while `terminate_when_unhealthy` (its known bug); v5
//! pays it only when healthy, adds the reward terms and `z_distance_from_origin` to `info`, and
//! takes `frame_skip` and `xml_file`.

use crate::env::{BoxSpace, Env, EnvError, Info, StepOutcome};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::{load_model, Version};

/// Keyword parameters and their defaults (identical in v4 and v5).
#[derive(Debug, Clone)]
pub struct HopperParams {
    pub frame_skip: usize,
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub healthy_reward: f64,
    pub terminate_when_unhealthy: bool,
    pub healthy_state_range: (f64, f64),
    pub healthy_z_range: (f64, f64),
    pub healthy_angle_range: (f64, f64),
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
}

impl Default for HopperParams {
    fn default() -> Self {
        HopperParams {
            frame_skip: 4,
            forward_reward_weight: 1.0,
            ctrl_cost_weight: 1e-3,
            healthy_reward: 1.0,
            terminate_when_unhealthy: true,
            healthy_state_range: (-100.0, 100.0),
            healthy_z_range: (0.7, f64::INFINITY),
            healthy_angle_range: (-0.2, 0.2),
            reset_noise_scale: 5e-3,
            exclude_current_positions_from_observation: true,
        }
    }
}

/// The Hopper task.
#[derive(Clone)]
pub struct Hopper {
    id: String,
    version: Version,
    p: HopperParams,
    base: MujocoEnv,
}

impl Hopper {
    pub fn new(version: Version, kwargs: &serde_json::Map<String, serde_json::Value>) -> Result<Self, EnvError> {
        let id = format!("Hopper-{}", version.suffix());
        let d = HopperParams::default();
        let mut k = Kwargs::new(&id, kwargs);
        let (xml, frame_skip) = k.model_options(version, d.frame_skip)?;
        let p = HopperParams {
            frame_skip,
            forward_reward_weight: k.f64("forward_reward_weight", d.forward_reward_weight)?,
            ctrl_cost_weight: k.f64("ctrl_cost_weight", d.ctrl_cost_weight)?,
            healthy_reward: k.f64("healthy_reward", d.healthy_reward)?,
            terminate_when_unhealthy: k.bool("terminate_when_unhealthy", d.terminate_when_unhealthy)?,
            healthy_state_range: k.range("healthy_state_range", d.healthy_state_range)?,
            healthy_z_range: k.range("healthy_z_range", d.healthy_z_range)?,
            healthy_angle_range: k.range("healthy_angle_range", d.healthy_angle_range)?,
            reset_noise_scale: k.f64("reset_noise_scale", d.reset_noise_scale)?,
            exclude_current_positions_from_observation: k
                .bool("exclude_current_positions_from_observation", d.exclude_current_positions_from_observation)?,
        };
        k.ignore("render_mode");
        let engine = k.engine_options()?;
        k.finish()?;
        let model = load_model(&id, "hopper", xml.as_deref())?;
        Ok(Hopper { id, version, p, base: MujocoEnv::new(model, frame_skip, engine)? })
    }

    pub fn params(&self) -> &HopperParams {
        &self.p
    }

    fn is_healthy(&self) -> bool {
        let (q, v) = (&self.base.data.qpos, &self.base.data.qvel);
        let (z, angle) = (q[1], q[2]);
        let (smin, smax) = self.p.healthy_state_range;
        let healthy_state = q[2..].iter().chain(v.iter()).all(|&x| smin < x && x < smax);
        let healthy_z = self.p.healthy_z_range.0 < z && z < self.p.healthy_z_range.1;
        let healthy_angle = self.p.healthy_angle_range.0 < angle && angle < self.p.healthy_angle_range.1;
        healthy_state && healthy_z && healthy_angle
    }

    fn healthy_reward(&self) -> f64 {
        match self.version {
            Version::V4 => {
                f64::from(u8::from(self.is_healthy() || self.p.terminate_when_unhealthy)) * self.p.healthy_reward
            }
            Version::V5 => f64::from(u8::from(self.is_healthy())) * self.p.healthy_reward,
        }
    }

    fn state_info(&self, info: &mut Info) {
        info.set("x_position", self.base.data.qpos[0]);
        if self.version == Version::V5 {
            info.set("z_distance_from_origin", self.base.data.qpos[1] - self.base.init_qpos[1]);
        }
    }
}

impl Env for Hopper {
    crate::mujoco_env_plumbing!();

    fn observation_space(&self) -> BoxSpace {
        BoxSpace::unbounded(
            self.base.model.nq + self.base.model.nv - usize::from(self.p.exclude_current_positions_from_observation),
        )
    }

    fn write_obs(&self, o: &mut Vec<f64>) {
        let (q, v) = (&self.base.data.qpos, &self.base.data.qvel);
        let skip = usize::from(self.p.exclude_current_positions_from_observation);
        o.clear();
        o.extend(q[skip..].iter().copied().chain(v.iter().map(|x| x.clamp(-10.0, 10.0))));
    }

    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info) {
        self.base.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Uniform);
        let mut info = Info::default();
        if self.version == Version::V5 {
            self.state_info(&mut info);
        }
        (self.obs(), info)
    }

    fn step_into(&mut self, action: &[f64], obs: &mut Vec<f64>) -> Result<StepOutcome, EnvError> {
        let stable = self.base.do_simulation(action)?;
        Ok(crate::finish_step(self, self.base.qpos_before_step(), action, stable, obs))
    }

    fn evaluate(&self, prev_qpos: &[f64], action: &[f64]) -> (f64, bool, Info) {
        let x_velocity = (self.base.data.qpos[0] - prev_qpos[0]) / self.base.dt();
        let forward_reward = self.p.forward_reward_weight * x_velocity;
        let healthy_reward = self.healthy_reward();
        let ctrl_cost = self.p.ctrl_cost_weight * action.iter().map(|a| a * a).sum::<f64>();
        let reward = forward_reward + healthy_reward - ctrl_cost;
        let terminated = !self.is_healthy() && self.p.terminate_when_unhealthy;
        let mut info = Info::default();
        self.state_info(&mut info);
        info.set("x_velocity", x_velocity);
        if self.version == Version::V5 {
            info.set("reward_forward", forward_reward);
            info.set("reward_ctrl", -ctrl_cost);
            info.set("reward_survive", healthy_reward);
        }
        (reward, terminated, info)
    }
}
