//! Ant-v4 and Ant-v5, as Gymnasium 1.4.0's `ant_v4.py` / `ant_v5.py` define them.
//!
//! A quadruped: torso on a free joint, four legs with hip and ankle hinges (8 motors, gear 150).
//! MuJoCo 0.01 s x frame_skip 5, RK4, contacts with margin 0.01.
//!
//! | obs | qpos[2..] (15-2 = 13; all 15 with positions), qvel (14), then clipped cfrc_ext: v4 with `use_contact_forces` all 14 bodies (84), v5 with `include_cfrc_ext_in_observation` bodies 1.. (78) |
//! | dims | v4: 27 (111 with contact forces); v5: 105 (27 without cfrc_ext) |
//! | reward | forward_reward_weight * dx/dt of the main body's xpos + healthy_reward - ctrl_cost_weight*|a|^2 - contact cost (v5 always; v4 only with use_contact_forces) |
//! | contact cost | contact_cost_weight * sum(clip(cfrc_ext, contact_force_range)^2) |
//! | healthy | state finite and healthy_z_range.0 <= qpos[2] <= healthy_z_range.1 (closed) |
//! | terminated | not healthy and terminate_when_unhealthy |
//! | reset | qpos0 + U(-s, s), s * N(0, 1) velocities, s = reset_noise_scale |
//!
//! The x-velocity uses the torso's `xpos` before and after the step; after an RK4 step MuJoCo's
//! xpos is that of the last Runge-Kutta stage, and so is ours. `cfrc_ext` is computed after each
//! step (mj_rnePostConstraint), is zero after a reset and is left as it was by `set_state`.
//! v4 quirks kept: healthy reward paid while `terminate_when_unhealthy` even when unhealthy;
//! `info["reward_ctrl"]` holds minus the contact cost when `use_contact_forces`.

use crate::env::{BoxSpace, Env, EnvError, Info, ObsBlock, StepOutcome};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::{load_model, Version};
use sim::derived::Derived;

/// Keyword parameters; defaults per version in `defaults`.
#[derive(Debug, Clone)]
pub struct AntParams {
    pub frame_skip: usize,
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub contact_cost_weight: f64,
    pub healthy_reward: f64,
    /// v5 `main_body` (body id); the torso in v4.
    pub main_body: usize,
    pub terminate_when_unhealthy: bool,
    pub healthy_z_range: (f64, f64),
    pub contact_force_range: (f64, f64),
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
    /// v4 `use_contact_forces` / v5 `include_cfrc_ext_in_observation` (v5 always pays the contact cost).
    pub contact_forces_in_obs: bool,
}

impl AntParams {
    pub fn defaults(v: Version) -> Self {
        AntParams {
            frame_skip: 5,
            forward_reward_weight: 1.0,
            ctrl_cost_weight: 0.5,
            contact_cost_weight: 5e-4,
            healthy_reward: 1.0,
            main_body: 1,
            terminate_when_unhealthy: true,
            healthy_z_range: (0.2, 1.0),
            contact_force_range: (-1.0, 1.0),
            reset_noise_scale: 0.1,
            exclude_current_positions_from_observation: true,
            contact_forces_in_obs: v == Version::V5,
        }
    }
}

/// The Ant task.
#[derive(Clone)]
pub struct Ant {
    id: String,
    version: Version,
    p: AntParams,
    base: MujocoEnv,
    derived: Derived,
    /// cfrc_ext as MuJoCo's data holds it (set after steps, zeroed at reset).
    cfrc_ext: Vec<[f64; 6]>,
}

impl Ant {
    pub fn new(version: Version, kwargs: &serde_json::Map<String, serde_json::Value>) -> Result<Self, EnvError> {
        let id = format!("Ant-{}", version.suffix());
        let d = AntParams::defaults(version);
        let mut k = Kwargs::new(&id, kwargs);
        let xml = k.string("xml_file")?;
        let mut p = d.clone();
        p.ctrl_cost_weight = k.f64("ctrl_cost_weight", d.ctrl_cost_weight)?;
        p.contact_cost_weight = k.f64("contact_cost_weight", d.contact_cost_weight)?;
        p.healthy_reward = k.f64("healthy_reward", d.healthy_reward)?;
        p.terminate_when_unhealthy = k.bool("terminate_when_unhealthy", d.terminate_when_unhealthy)?;
        p.healthy_z_range = k.range("healthy_z_range", d.healthy_z_range)?;
        p.contact_force_range = k.range("contact_force_range", d.contact_force_range)?;
        p.reset_noise_scale = k.f64("reset_noise_scale", d.reset_noise_scale)?;
        p.exclude_current_positions_from_observation =
            k.bool("exclude_current_positions_from_observation", d.exclude_current_positions_from_observation)?;
        let mut main_body_name = None;
        match version {
            Version::V4 => {
                p.contact_forces_in_obs = k.bool("use_contact_forces", d.contact_forces_in_obs)?;
            }
            Version::V5 => {
                k.ignore("default_camera_config");
                p.frame_skip = k.usize("frame_skip", d.frame_skip)?;
                p.forward_reward_weight = k.f64("forward_reward_weight", d.forward_reward_weight)?;
                p.contact_forces_in_obs = k.bool("include_cfrc_ext_in_observation", d.contact_forces_in_obs)?;
                main_body_name = k.string("main_body").ok().flatten();
                if main_body_name.is_none() {
                    p.main_body = k.usize("main_body", d.main_body)?;
                }
            }
        }
        k.ignore("render_mode");
        let engine = k.engine_options()?;
        k.finish()?;
        let model = load_model(&id, "ant", xml.as_deref())?;
        if let Some(name) = main_body_name {
            p.main_body = model.body_id(&name).ok_or_else(|| EnvError::Kwarg {
                env: id.clone(),
                key: "main_body".into(),
                msg: format!("no body named '{name}'"),
            })?;
        } else if version == Version::V4 {
            p.main_body = model.body_id("torso").expect("ant has a torso");
        }
        if p.main_body == 0 || p.main_body >= model.bodies.len() {
            return Err(EnvError::Kwarg {
                env: id,
                key: "main_body".into(),
                msg: format!("body id {} out of range 1..{}", p.main_body, model.bodies.len()),
            });
        }
        let derived = Derived::new(&model);
        let nb = model.bodies.len();
        let base = MujocoEnv::new(model, p.frame_skip, engine)?;
        Ok(Ant { id, version, p, base, derived, cfrc_ext: vec![[0.0; 6]; nb] })
    }

    pub fn params(&self) -> &AntParams {
        &self.p
    }

    fn main_xy(&self) -> [f64; 2] {
        let x = self.base.data.xpos[self.base.model.bodies[self.p.main_body].link];
        [x.x, x.y]
    }

    fn is_healthy(&self) -> bool {
        let (q, v) = (&self.base.data.qpos, &self.base.data.qvel);
        let finite = q.iter().chain(v).all(|x| x.is_finite());
        let (lo, hi) = self.p.healthy_z_range;
        finite && lo <= q[2] && q[2] <= hi
    }

    fn clipped(&self, x: f64) -> f64 {
        x.clamp(self.p.contact_force_range.0, self.p.contact_force_range.1)
    }

    fn contact_cost(&self) -> f64 {
        let s: f64 = self.cfrc_ext.iter().flatten().map(|&x| self.clipped(x).powi(2)).sum();
        self.p.contact_cost_weight * s
    }

    fn reward(&self, xy_before: [f64; 2], action: &[f64]) -> (f64, bool, Info) {
        let xy = self.main_xy();
        let dt = self.base.dt();
        let (vx, vy) = ((xy[0] - xy_before[0]) / dt, (xy[1] - xy_before[1]) / dt);
        let healthy = self.is_healthy();
        let forward_reward = self.p.forward_reward_weight * vx;
        let healthy_reward = match self.version {
            Version::V4 => f64::from(u8::from(healthy || self.p.terminate_when_unhealthy)) * self.p.healthy_reward,
            Version::V5 => f64::from(u8::from(healthy)) * self.p.healthy_reward,
        };
        let ctrl_cost = self.p.ctrl_cost_weight * action.iter().map(|a| a * a).sum::<f64>();
        let pays_contact = self.version == Version::V5 || self.p.contact_forces_in_obs;
        let contact_cost = if pays_contact { self.contact_cost() } else { 0.0 };
        let reward = forward_reward + healthy_reward - ctrl_cost - contact_cost;
        let mut info = Info::default();
        info.set("reward_forward", forward_reward);
        info.set("reward_survive", healthy_reward);
        info.set("x_velocity", vx);
        info.set("y_velocity", vy);
        let q = &self.base.data.qpos;
        match self.version {
            Version::V4 => {
                info.set("reward_ctrl", if self.p.contact_forces_in_obs { -contact_cost } else { -ctrl_cost });
                info.set("x_position", xy[0]);
                info.set("y_position", xy[1]);
                info.set("distance_from_origin", xy[0].hypot(xy[1]));
                info.set("forward_reward", forward_reward);
            }
            Version::V5 => {
                info.set("reward_ctrl", -ctrl_cost);
                info.set("reward_contact", -contact_cost);
                info.set("x_position", q[0]);
                info.set("y_position", q[1]);
                info.set("distance_from_origin", q[0].hypot(q[1]));
            }
        }
        (reward, !healthy && self.p.terminate_when_unhealthy, info)
    }
}

impl Env for Ant {
    crate::mujoco_env_plumbing!();

    fn observation_space(&self) -> BoxSpace {
        let m = &self.base.model;
        let mut n = m.nq + m.nv - if self.p.exclude_current_positions_from_observation { 2 } else { 0 };
        if self.p.contact_forces_in_obs {
            n += 6 * match self.version {
                Version::V4 => m.bodies.len(),
                Version::V5 => m.bodies.len() - 1,
            };
        }
        BoxSpace::unbounded(n)
    }
    fn write_obs(&self, o: &mut Vec<f64>) {
        let (q, v) = (&self.base.data.qpos, &self.base.data.qvel);
        let skip = if self.p.exclude_current_positions_from_observation { 2 } else { 0 };
        o.clear();
        o.extend(q[skip..].iter().chain(v.iter()));
        if self.p.contact_forces_in_obs {
            let first = if self.version == Version::V4 { 0 } else { 1 };
            o.extend(self.cfrc_ext[first..].iter().flatten().map(|&x| self.clipped(x)));
        }
    }
    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info) {
        let (qpos, _) = self.base.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Normal);
        self.cfrc_ext.iter_mut().for_each(|f| *f = [0.0; 6]);
        let mut info = Info::default();
        if self.version == Version::V5 {
            info.set("x_position", qpos[0]);
            info.set("y_position", qpos[1]);
            info.set("distance_from_origin", qpos[0].hypot(qpos[1]));
        }
        (self.obs(), info)
    }
    fn step_into(&mut self, action: &[f64], obs: &mut Vec<f64>) -> Result<StepOutcome, EnvError> {
        // The reward reads positions before and after the step as MuJoCo's data holds them.
        let before = self.main_xy();
        let stable = self.base.do_simulation(action)?;
        // Gymnasium calls mj_rnePostConstraint after stepping: cfrc_ext of the last RK stage.
        self.base.external_forces(&mut self.derived);
        self.cfrc_ext.copy_from_slice(&self.derived.cfrc_ext);
        Ok(crate::assemble_step(self, self.reward(before, action), stable, obs))
    }
    /// After `set_state(prev)` the torso's xpos is its qpos position, which is what the step starts from.
    fn evaluate(&self, prev_qpos: &[f64], action: &[f64]) -> (f64, bool, Info) {
        self.reward([prev_qpos[0], prev_qpos[1]], action)
    }
    fn obs_blocks(&self) -> Vec<ObsBlock> {
        let m = &self.base.model;
        let skip = if self.p.exclude_current_positions_from_observation { 2 } else { 0 };
        let block = |name, len, state_function| ObsBlock { name, len, state_function };
        let mut v = vec![block("qpos", m.nq - skip, true), block("qvel", m.nv, true)];
        if self.p.contact_forces_in_obs {
            let nb = if self.version == Version::V4 { m.bodies.len() } else { m.bodies.len() - 1 };
            v.push(block("cfrc_ext", 6 * nb, false));
        }
        v
    }
    fn reward_is_state_function(&self) -> bool {
        false
    }
}
