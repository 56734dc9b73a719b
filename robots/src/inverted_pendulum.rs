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

use crate::env::{BoxSpace, Env, EnvError, Info, StepOutcome};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::{load_model, Version};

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
    id: String,
    version: Version,
    p: InvertedPendulumParams,
    base: MujocoEnv,
}

impl InvertedPendulum {
    pub fn new(version: Version, kwargs: &serde_json::Map<String, serde_json::Value>) -> Result<Self, EnvError> {
        let id = format!("InvertedPendulum-{}", version.suffix());
        let d = InvertedPendulumParams::default();
        let mut k = Kwargs::new(&id, kwargs);
        let mut xml = None;
        let p = match version {
            Version::V5 => {
                xml = k.string("xml_file")?;
                k.ignore("default_camera_config");
                InvertedPendulumParams {
                    frame_skip: k.usize("frame_skip", d.frame_skip)?,
                    reset_noise_scale: k.f64("reset_noise_scale", d.reset_noise_scale)?,
                }
            }
            Version::V4 => d,
        };
        k.ignore("render_mode");
        let engine = k.engine_options()?;
        k.finish()?;
        let model = load_model(&id, "inverted_pendulum", xml.as_deref())?;
        let frame_skip = p.frame_skip;
        Ok(InvertedPendulum { id, version, p, base: MujocoEnv::new(model, frame_skip, engine)? })
    }

    pub fn params(&self) -> &InvertedPendulumParams {
        &self.p
    }

    /// Gymnasium: `not np.isfinite(obs).all() or np.abs(obs[1]) > 0.2`, with obs = (qpos, qvel).
    fn terminated(&self) -> bool {
        let (q, v) = (&self.base.data.qpos, &self.base.data.qvel);
        !q.iter().chain(v.iter()).all(|x| x.is_finite()) || q[1].abs() > MAX_POLE_ANGLE
    }
}

impl Env for InvertedPendulum {
    crate::mujoco_env_plumbing!();

    fn observation_space(&self) -> BoxSpace {
        BoxSpace::unbounded(self.base.model.nq + self.base.model.nv)
    }

    fn write_obs(&self, o: &mut Vec<f64>) {
        o.clear();
        o.extend(self.base.data.qpos.iter().chain(self.base.data.qvel.iter()));
    }

    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info) {
        self.base.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Uniform);
        (self.obs(), Info::default())
    }

    fn step_into(&mut self, action: &[f64], obs: &mut Vec<f64>) -> Result<StepOutcome, EnvError> {
        let stable = self.base.do_simulation(action)?;
        Ok(crate::finish_step(self, self.base.qpos_before_step(), action, stable, obs))
    }

    fn evaluate(&self, _prev_qpos: &[f64], _action: &[f64]) -> (f64, bool, Info) {
        let terminated = self.terminated();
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
