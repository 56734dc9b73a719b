//! InvertedPendulum-v4 and InvertedPendulum-v5, as Gymnasium 1.4.0's `inverted_pendulum_v4.py` /
//! `inverted_pendulum_v5.py` define them.
//!
//! A cart on a slide joint (`slider`, range [-1, 1] m, along a rail) carrying a pole on a hinge
//! (`hinge`, range [-90, 90] deg). All geoms have contype 0: nothing collides; the only
//! constraints are the joint limits. RK4, timestep 0.02.
//!
//! | obs (4)     | qpos (cart position, pole angle), then qvel, unclipped                          |
//! | action (1)  | force on the cart, in [-3, 3], gear 100                                           |
//! | reward      | v4: 1 on every step; v5: 1 if not terminated, else 0                              |
//! | terminated  | obs not all finite, or |pole angle| = |qpos[1]| > 0.2 (always on: no kwarg)     |
//! | reset       | qpos0 + U(-s, s), U(-s, s) velocities; s = 0.01 in v4, `reset_noise_scale` in v5 |
//!
//! v4 takes no task keyword parameters (only rendering ones) and returns an empty `info`; v5 takes
//! `xml_file`, `frame_skip`, `default_camera_config` and `reset_noise_scale`, returns
//! `info["reward_survive"]` (= the reward) from `step`, and an empty reset info (as v4).

use crate::assets::load_model;
use crate::env::{EnvError, Info, ObsBlock};
use crate::gym::{self, Version};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::task::Task;
use serde_json::{Map, Value};

/// Keyword parameters and their defaults (v4 has them fixed at these values).
#[derive(Debug, Clone)]
pub struct InvertedPendulumParams {
    pub frame_skip: usize,
    pub reset_noise_scale: f64,
}

impl Default for InvertedPendulumParams {
    fn default() -> Self {
        InvertedPendulumParams { frame_skip: 2, reset_noise_scale: 0.01 }
    }
}

/// The pole angle beyond which the episode ends (Gymnasium's hard-coded 0.2 rad).
pub const MAX_POLE_ANGLE: f64 = 0.2;

/// The InvertedPendulum task.
#[derive(Clone)]
pub struct InvertedPendulum {
    id: &'static str,
    version: Version,
    p: InvertedPendulumParams,
}

impl InvertedPendulum {
    pub fn params(&self) -> &InvertedPendulumParams {
        &self.p
    }

    /// Gymnasium: `not np.isfinite(obs).all() or np.abs(obs[1]) > 0.2`, with obs = (qpos, qvel).
    fn terminated(sim: &MujocoEnv) -> bool {
        let (q, v) = (&sim.data.qpos, &sim.data.qvel);
        !q.iter().chain(v.iter()).all(|x| x.is_finite()) || q[1].abs() > MAX_POLE_ANGLE
    }
}

impl Task for InvertedPendulum {
    /// The reward reads nothing from before the step.
    type Before = ();

    fn from_kwargs(
        id: &'static str,
        version: Version,
        kwargs: &Map<String, Value>,
    ) -> Result<(Self, MujocoEnv), EnvError> {
        let d = InvertedPendulumParams::default();
        let mut k = Kwargs::new(id, kwargs);
        let mut xml = None;
        let p = match version {
            Version::V5 => {
                xml = k.string("xml_file")?;
                k.ignore("default_camera_config");
                InvertedPendulumParams {
                    frame_skip: k.usize("frame_skip", d.frame_skip)?,
                    reset_noise_scale: k.noise_scale("reset_noise_scale", d.reset_noise_scale)?,
                }
            }
            Version::V4 => d,
        };
        let engine = k.engine_and_finish()?;
        let sim = MujocoEnv::new(load_model(id, "inverted_pendulum", xml.as_deref())?, p.frame_skip, engine)?;
        Ok((InvertedPendulum { id, version, p }, sim))
    }

    fn id(&self) -> &str {
        self.id
    }

    fn obs_blocks(&self, sim: &MujocoEnv) -> Vec<ObsBlock> {
        gym::one_block(sim.model.nq + sim.model.nv)
    }

    fn write_obs(&self, sim: &MujocoEnv, o: &mut Vec<f64>) {
        gym::write_qpos_qvel(sim, 0, f64::INFINITY, o);
    }

    fn reset(&mut self, sim: &mut MujocoEnv, seed: Option<u64>) -> Info {
        sim.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Uniform);
        Info::default()
    }

    fn before_from_qpos(&self, _sim: &MujocoEnv, _qpos: &[f64]) {}

    fn reward(&self, sim: &MujocoEnv, _before: (), _action: &[f64]) -> (f64, bool, Info) {
        let terminated = Self::terminated(sim);
        let mut info = Info::default();
        let reward = match self.version {
            Version::V4 => 1.0,
            Version::V5 => {
                let r = f64::from(u8::from(!terminated));
                info.set("reward_survive", r);
                r
            }
        };
        (reward, terminated, info)
    }
}
