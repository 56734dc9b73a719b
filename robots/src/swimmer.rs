//! Swimmer-v4 and Swimmer-v5, as Gymnasium 1.4.0's `swimmer_v4.py` / `swimmer_v5.py` define them.
//!
//! A planar three-segment swimmer (torso, mid, back capsules) in a viscous fluid (MuJoCo's
//! inertia-box fluid model: density 4000, viscosity 0.1), moving on root joints slider1 (x),
//! slider2 (y) and free_body_rot (hinge about z), with hinges motor1_rot and motor2_rot between
//! the segments. Integrator RK4, timestep 0.01, no contacts (every geom has contype 0).
//!
//! | obs (8, or 10 with positions) | qpos[2..] (or qpos), then qvel (unclipped)                     |
//! | action (2)                    | torques on motor1_rot, motor2_rot, in [-1, 1], gear 150        |
//! | reward                        | forward_reward_weight * dx/dt - ctrl_cost_weight * |a|^2, x = qpos[0] |
//! | terminated                    | never (episodes end by TimeLimit at 1000 steps)                |
//! | reset                         | qpos0 + U(-s, s), qvel U(-s, s), s = reset_noise_scale         |
//!
//! v4 and v5 compute the same reward and observation. v4's `info` also carries `reward_fwd` and
//! `forward_reward` (both the forward reward) and its reset `info` is empty; v5 names the forward
//! term `reward_forward`, returns `x_position`, `y_position` and `distance_from_origin` from reset,
//! and takes `xml_file`, `frame_skip` and `default_camera_config`.

use crate::env::{BoxSpace, Env, EnvError, Info, StepOutcome};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::{load_model, Version};

/// Keyword parameters and their defaults (identical in v4 and v5).
#[derive(Debug, Clone)]
pub struct SwimmerParams {
    pub frame_skip: usize,
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
}

impl Default for SwimmerParams {
    fn default() -> Self {
        SwimmerParams {
            frame_skip: 4,
            forward_reward_weight: 1.0,
            ctrl_cost_weight: 1e-4,
            reset_noise_scale: 0.1,
            exclude_current_positions_from_observation: true,
        }
    }
}

/// The Swimmer task.
#[derive(Clone)]
pub struct Swimmer {
    id: String,
    version: Version,
    p: SwimmerParams,
    base: MujocoEnv,
}

impl Swimmer {
    pub fn new(version: Version, kwargs: &serde_json::Map<String, serde_json::Value>) -> Result<Self, EnvError> {
        let id = format!("Swimmer-{}", version.suffix());
        let d = SwimmerParams::default();
        let mut k = Kwargs::new(&id, kwargs);
        let (xml, frame_skip) = k.model_options(version, d.frame_skip)?;
        let p = SwimmerParams {
            frame_skip,
            forward_reward_weight: k.f64("forward_reward_weight", d.forward_reward_weight)?,
            ctrl_cost_weight: k.f64("ctrl_cost_weight", d.ctrl_cost_weight)?,
            reset_noise_scale: k.f64("reset_noise_scale", d.reset_noise_scale)?,
            exclude_current_positions_from_observation: k
                .bool("exclude_current_positions_from_observation", d.exclude_current_positions_from_observation)?,
        };
        k.ignore("render_mode");
        let engine = k.engine_options()?;
        k.finish()?;
        let model = load_model(&id, "swimmer", xml.as_deref())?;
        Ok(Swimmer { id, version, p, base: MujocoEnv::new(model, frame_skip, engine)? })
    }

    pub fn params(&self) -> &SwimmerParams {
        &self.p
    }

    /// Number of leading qpos entries left out of the observation (x and y).
    fn skipped(&self) -> usize {
        2 * usize::from(self.p.exclude_current_positions_from_observation)
    }

    fn position_info(&self, info: &mut Info) {
        let (x, y) = (self.base.data.qpos[0], self.base.data.qpos[1]);
        info.set("x_position", x);
        info.set("y_position", y);
        // numpy.linalg.norm(ord=2) of a vector: sqrt(x.x).
        info.set("distance_from_origin", (x * x + y * y).sqrt());
    }
}

impl Env for Swimmer {
    crate::mujoco_env_plumbing!();

    fn observation_space(&self) -> BoxSpace {
        BoxSpace::unbounded(self.base.model.nq + self.base.model.nv - self.skipped())
    }

    fn write_obs(&self, o: &mut Vec<f64>) {
        let (q, v) = (&self.base.data.qpos, &self.base.data.qvel);
        o.clear();
        o.extend(q[self.skipped()..].iter().chain(v.iter()));
    }

    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info) {
        self.base.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Uniform);
        let mut info = Info::default();
        if self.version == Version::V5 {
            self.position_info(&mut info);
        }
        (self.obs(), info)
    }

    fn step_into(&mut self, action: &[f64], obs: &mut Vec<f64>) -> Result<StepOutcome, EnvError> {
        let stable = self.base.do_simulation(action)?;
        Ok(crate::finish_step(self, self.base.qpos_before_step(), action, stable, obs))
    }

    fn evaluate(&self, prev_qpos: &[f64], action: &[f64]) -> (f64, bool, Info) {
        let q = &self.base.data.qpos;
        let x_velocity = (q[0] - prev_qpos[0]) / self.base.dt();
        let y_velocity = (q[1] - prev_qpos[1]) / self.base.dt();
        let forward_reward = self.p.forward_reward_weight * x_velocity;
        let ctrl_cost = self.p.ctrl_cost_weight * action.iter().map(|a| a * a).sum::<f64>();
        let reward = forward_reward - ctrl_cost;
        let mut info = Info::default();
        self.position_info(&mut info);
        info.set("x_velocity", x_velocity);
        info.set("y_velocity", y_velocity);
        info.set("reward_ctrl", -ctrl_cost);
        match self.version {
            Version::V4 => {
                info.set("reward_fwd", forward_reward);
                info.set("forward_reward", forward_reward);
            }
            Version::V5 => info.set("reward_forward", forward_reward),
        }
        (reward, false, info)
    }
}
