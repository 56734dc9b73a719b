//! Walker2d-v4 and Walker2d-v5, as Gymnasium 1.4.0's `walker2d_v4.py` / `walker2d_v5.py` define them.
//!
//! A planar biped: a torso on root joints rootx (slide), rootz (slide, ref 1.25: qpos[1] is the
//! torso height) and rooty, and two legs (thigh, leg, foot) with hinges at hip, knee and ankle.
//! The robot's geoms collide with the floor only (contype 1, conaffinity 0: no self contacts).
//!
//! | obs (17, or 18 with positions) | qpos[1..] (or qpos), then clip(qvel, -10, 10)            |
//! | action (6)                     | torques on thigh, leg, foot, thigh_left, leg_left, foot_left joints, in [-1, 1], gear 100 |
//! | reward                         | healthy_reward + forward_reward_weight * dx/dt - ctrl_cost_weight * |a|^2 |
//! | healthy                        | z = qpos[1] in z range, angle = qpos[2] in angle range (open intervals) |
//! | terminated                     | not healthy and terminate_when_unhealthy                 |
//! | reset                          | qpos0 + U(-s, s), U(-s, s) velocities, s = reset_noise_scale |
//!
//! v4 uses `walker2d.xml` (right foot friction 0.9, left 1.9) and pays the healthy reward on every
//! step while `terminate_when_unhealthy` (its known bug). v5 uses `walker2d_v5.xml` (both feet
//! 1.9), pays the healthy reward only when healthy, adds the reward terms and
//! `z_distance_from_origin` to `info` (and `x_position`, `z_distance_from_origin` to the reset
//! info), and takes `xml_file`, `frame_skip` and `default_camera_config`. v5's `xml_file` may be
//! `walker2d_v5.xml` (the default) or `walker2d.xml` (v4's model; both ship with Gymnasium and are
//! built in here), or a `.urdf` with its `.toml` sidecar beside it.

use crate::env::{BoxSpace, Env, EnvError, Info, StepOutcome};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::{load_model, Version};

/// Keyword parameters and their defaults (identical in v4 and v5; v4 fixes `frame_skip` at 4).
#[derive(Debug, Clone)]
pub struct Walker2dParams {
    pub frame_skip: usize,
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub healthy_reward: f64,
    pub terminate_when_unhealthy: bool,
    pub healthy_z_range: (f64, f64),
    pub healthy_angle_range: (f64, f64),
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
}

impl Default for Walker2dParams {
    fn default() -> Self {
        Walker2dParams {
            frame_skip: 4,
            forward_reward_weight: 1.0,
            ctrl_cost_weight: 1e-3,
            healthy_reward: 1.0,
            terminate_when_unhealthy: true,
            healthy_z_range: (0.8, 2.0),
            healthy_angle_range: (-1.0, 1.0),
            reset_noise_scale: 5e-3,
            exclude_current_positions_from_observation: true,
        }
    }
}

/// The Walker2d task.
#[derive(Clone)]
pub struct Walker2d {
    id: String,
    version: Version,
    p: Walker2dParams,
    base: MujocoEnv,
}

impl Walker2d {
    pub fn new(version: Version, kwargs: &serde_json::Map<String, serde_json::Value>) -> Result<Self, EnvError> {
        let id = format!("Walker2d-{}", version.suffix());
        let d = Walker2dParams::default();
        let mut k = Kwargs::new(&id, kwargs);
        let (xml, frame_skip) = k.model_options(version, d.frame_skip)?;
        let p = Walker2dParams {
            frame_skip,
            forward_reward_weight: k.f64("forward_reward_weight", d.forward_reward_weight)?,
            ctrl_cost_weight: k.f64("ctrl_cost_weight", d.ctrl_cost_weight)?,
            healthy_reward: k.f64("healthy_reward", d.healthy_reward)?,
            terminate_when_unhealthy: k.bool("terminate_when_unhealthy", d.terminate_when_unhealthy)?,
            healthy_z_range: k.range("healthy_z_range", d.healthy_z_range)?,
            healthy_angle_range: k.range("healthy_angle_range", d.healthy_angle_range)?,
            reset_noise_scale: k.f64("reset_noise_scale", d.reset_noise_scale)?,
            exclude_current_positions_from_observation: k
                .bool("exclude_current_positions_from_observation", d.exclude_current_positions_from_observation)?,
        };
        k.ignore("render_mode");
        let engine = k.engine_options()?;
        k.finish()?;
        // v4's model has the unequal foot frictions; v5's default file has both at 1.9. Gymnasium
        // ships both files, so v5's xml_file may also name v4's `walker2d.xml`.
        let (robot, xml) = match (version, xml.as_deref()) {
            (Version::V4, _) | (Version::V5, Some("walker2d.xml")) => ("walker2d", None),
            (Version::V5, _) => ("walker2d_v5", xml),
        };
        let model = load_model(&id, robot, xml.as_deref())?;
        Ok(Walker2d { id, version, p, base: MujocoEnv::new(model, frame_skip, engine)? })
    }

    pub fn params(&self) -> &Walker2dParams {
        &self.p
    }

    fn is_healthy(&self) -> bool {
        let q = &self.base.data.qpos;
        let (z, angle) = (q[1], q[2]);
        let healthy_z = self.p.healthy_z_range.0 < z && z < self.p.healthy_z_range.1;
        let healthy_angle = self.p.healthy_angle_range.0 < angle && angle < self.p.healthy_angle_range.1;
        healthy_z && healthy_angle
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

impl Env for Walker2d {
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
