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

use crate::assets::load_model;
use crate::env::{EnvError, Info, ObsBlock};
use crate::gym::{self, Version};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::task::Task;
use serde_json::{Map, Value};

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
    id: &'static str,
    version: Version,
    p: SwimmerParams,
}

impl Swimmer {
    pub fn params(&self) -> &SwimmerParams {
        &self.p
    }

    /// Number of leading qpos entries left out of the observation (x and y).
    fn skipped(&self) -> usize {
        2 * usize::from(self.p.exclude_current_positions_from_observation)
    }

    fn position_info(sim: &MujocoEnv, info: &mut Info) {
        let (x, y) = (sim.data.qpos[0], sim.data.qpos[1]);
        info.set("x_position", x);
        info.set("y_position", y);
        // numpy.linalg.norm(ord=2) of a vector: sqrt(x.x).
        info.set("distance_from_origin", (x * x + y * y).sqrt());
    }
}

impl Task for Swimmer {
    /// (x, y) = qpos[0..2].
    type Before = [f64; 2];

    fn from_kwargs(
        id: &'static str,
        version: Version,
        kwargs: &Map<String, Value>,
    ) -> Result<(Self, MujocoEnv), EnvError> {
        let d = SwimmerParams::default();
        let mut k = Kwargs::new(id, kwargs);
        let (xml, frame_skip) = k.model_options(version, d.frame_skip)?;
        let p = SwimmerParams {
            frame_skip,
            forward_reward_weight: k.f64("forward_reward_weight", d.forward_reward_weight)?,
            ctrl_cost_weight: k.f64("ctrl_cost_weight", d.ctrl_cost_weight)?,
            reset_noise_scale: k.noise_scale("reset_noise_scale", d.reset_noise_scale)?,
            exclude_current_positions_from_observation: k
                .bool("exclude_current_positions_from_observation", d.exclude_current_positions_from_observation)?,
        };
        let engine = k.engine_and_finish()?;
        let sim = MujocoEnv::new(load_model(id, "swimmer", xml.as_deref())?, frame_skip, engine)?;
        Ok((Swimmer { id, version, p }, sim))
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
        sim.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Uniform);
        let mut info = Info::default();
        if self.version == Version::V5 {
            Self::position_info(sim, &mut info);
        }
        info
    }

    fn before_from_qpos(&self, _sim: &MujocoEnv, qpos: &[f64]) -> [f64; 2] {
        [qpos[0], qpos[1]]
    }

    fn reward(&self, sim: &MujocoEnv, before: [f64; 2], action: &[f64]) -> (f64, bool, Info) {
        let q = &sim.data.qpos;
        let x_velocity = (q[0] - before[0]) / sim.dt();
        let y_velocity = (q[1] - before[1]) / sim.dt();
        let forward_reward = self.p.forward_reward_weight * x_velocity;
        let ctrl_cost = gym::ctrl_cost(self.p.ctrl_cost_weight, action);
        let reward = forward_reward - ctrl_cost;
        let mut info = Info::default();
        Self::position_info(sim, &mut info);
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
