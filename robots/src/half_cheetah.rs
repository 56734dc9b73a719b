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

use crate::env::{BoxSpace, Env, EnvError, Info, StepOutcome};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::{load_model, Version};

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
    id: String,
    version: Version,
    p: HalfCheetahParams,
    base: MujocoEnv,
}

impl HalfCheetah {
    pub fn new(version: Version, kwargs: &serde_json::Map<String, serde_json::Value>) -> Result<Self, EnvError> {
        let id = format!("HalfCheetah-{}", version.suffix());
        let d = HalfCheetahParams::default();
        let mut k = Kwargs::new(&id, kwargs);
        let (xml, frame_skip) = k.model_options(version, d.frame_skip)?;
        let p = HalfCheetahParams {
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
        let model = load_model(&id, "half_cheetah", xml.as_deref())?;
        Ok(HalfCheetah { id, version, p, base: MujocoEnv::new(model, frame_skip, engine)? })
    }

    pub fn params(&self) -> &HalfCheetahParams {
        &self.p
    }
}

impl Env for HalfCheetah {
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
        o.extend(q[skip..].iter().chain(v.iter()));
    }

    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info) {
        // Gaussian velocity noise: init_qvel + s * standard_normal(nv).
        self.base.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Normal);
        let mut info = Info::default();
        if self.version == Version::V5 {
            info.set("x_position", self.base.data.qpos[0]);
        }
        (self.obs(), info)
    }

    fn step_into(&mut self, action: &[f64], obs: &mut Vec<f64>) -> Result<StepOutcome, EnvError> {
        let stable = self.base.do_simulation(action)?;
        Ok(crate::finish_step(self, self.base.qpos_before_step(), action, stable, obs))
    }

    fn evaluate(&self, prev_qpos: &[f64], action: &[f64]) -> (f64, bool, Info) {
        let x_position = self.base.data.qpos[0];
        let x_velocity = (x_position - prev_qpos[0]) / self.base.dt();
        let forward_reward = self.p.forward_reward_weight * x_velocity;
        let ctrl_cost = self.p.ctrl_cost_weight * action.iter().map(|a| a * a).sum::<f64>();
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
