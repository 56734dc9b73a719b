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

use crate::assets::load_model;
use crate::env::{EnvError, Info, ObsBlock};
use crate::gym::{self, ContactForces, Version};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::task::Task;
use serde_json::{Map, Value};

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
    id: &'static str,
    version: Version,
    p: AntParams,
    contact: ContactForces,
}

impl Ant {
    pub fn params(&self) -> &AntParams {
        &self.p
    }

    /// Leading qpos entries left out of the observation (x and y).
    fn skipped(&self) -> usize {
        if self.p.exclude_current_positions_from_observation {
            2
        } else {
            0
        }
    }

    /// The first body whose contact forces the observation holds (v5 leaves out the world).
    fn first_cfrc_body(&self) -> usize {
        match self.version {
            Version::V4 => 0,
            Version::V5 => 1,
        }
    }

    fn main_xy(&self, sim: &MujocoEnv) -> [f64; 2] {
        let x = sim.data.xpos[sim.model.bodies[self.p.main_body].link];
        [x.x, x.y]
    }

    fn is_healthy(&self, sim: &MujocoEnv) -> bool {
        let (q, v) = (&sim.data.qpos, &sim.data.qvel);
        let finite = q.iter().chain(v).all(|x| x.is_finite());
        let (lo, hi) = self.p.healthy_z_range;
        finite && lo <= q[2] && q[2] <= hi
    }

    fn clipped(&self, x: f64) -> f64 {
        x.clamp(self.p.contact_force_range.0, self.p.contact_force_range.1)
    }

    fn contact_cost(&self) -> f64 {
        let s: f64 = self.contact.cfrc_ext().iter().flatten().map(|&x| self.clipped(x).powi(2)).sum();
        self.p.contact_cost_weight * s
    }
}

impl Task for Ant {
    /// The main body's (x, y).
    type Before = [f64; 2];

    fn from_kwargs(
        id: &'static str,
        version: Version,
        kwargs: &Map<String, Value>,
    ) -> Result<(Self, MujocoEnv), EnvError> {
        let d = AntParams::defaults(version);
        let mut k = Kwargs::new(id, kwargs);
        let xml = k.string("xml_file")?;
        let mut p = d.clone();
        p.ctrl_cost_weight = k.f64("ctrl_cost_weight", d.ctrl_cost_weight)?;
        p.contact_cost_weight = k.f64("contact_cost_weight", d.contact_cost_weight)?;
        p.healthy_reward = k.f64("healthy_reward", d.healthy_reward)?;
        p.terminate_when_unhealthy = k.bool("terminate_when_unhealthy", d.terminate_when_unhealthy)?;
        p.healthy_z_range = k.range("healthy_z_range", d.healthy_z_range)?;
        p.contact_force_range = k.range("contact_force_range", d.contact_force_range)?;
        p.reset_noise_scale = k.noise_scale("reset_noise_scale", d.reset_noise_scale)?;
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
        let engine = k.engine_and_finish()?;
        let model = load_model(id, "ant", xml.as_deref())?;
        let bad_body = |msg: String| EnvError::Kwarg { env: id.into(), key: "main_body".into(), msg };
        if let Some(name) = main_body_name {
            p.main_body = model.body_id(&name).ok_or_else(|| bad_body(format!("no body named '{name}'")))?;
        } else if version == Version::V4 {
            p.main_body = model.body_id("torso").expect("ant has a torso");
        }
        if p.main_body == 0 || p.main_body >= model.bodies.len() {
            return Err(bad_body(format!("body id {} out of range 1..{}", p.main_body, model.bodies.len())));
        }
        let contact = ContactForces::new(&model);
        let sim = MujocoEnv::new(model, p.frame_skip, engine)?;
        Ok((Ant { id, version, p, contact }, sim))
    }

    fn id(&self) -> &str {
        self.id
    }

    fn obs_blocks(&self, sim: &MujocoEnv) -> Vec<ObsBlock> {
        let mut v = gym::qpos_qvel_blocks(sim, self.skipped());
        if self.p.contact_forces_in_obs {
            let nb = sim.model.bodies.len() - self.first_cfrc_body();
            v.push(ObsBlock { name: "cfrc_ext", len: 6 * nb, state_function: false });
        }
        v
    }

    fn write_obs(&self, sim: &MujocoEnv, o: &mut Vec<f64>) {
        gym::write_qpos_qvel(sim, self.skipped(), f64::INFINITY, o);
        if self.p.contact_forces_in_obs {
            o.extend(self.contact.cfrc_ext()[self.first_cfrc_body()..].iter().flatten().map(|&x| self.clipped(x)));
        }
    }

    fn reset(&mut self, sim: &mut MujocoEnv, seed: Option<u64>) -> Info {
        let (qpos, _) = sim.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Normal);
        self.contact.clear();
        gym::xy_reset_info(self.version, &qpos)
    }

    /// After `set_state(qpos)` the main body's xpos is that of qpos (the torso's: its free
    /// joint's position).
    fn before_from_qpos(&self, _sim: &MujocoEnv, qpos: &[f64]) -> [f64; 2] {
        [qpos[0], qpos[1]]
    }

    /// The reward reads the main body's xpos before and after the step as MuJoCo's data holds
    /// them (after an RK4 step, those of its last stage).
    fn before_step(&self, sim: &MujocoEnv) -> [f64; 2] {
        self.main_xy(sim)
    }

    fn after_simulate(&mut self, sim: &MujocoEnv) {
        self.contact.after_step(sim);
    }

    fn reward(&self, sim: &MujocoEnv, xy_before: [f64; 2], action: &[f64]) -> (f64, bool, Info) {
        let xy = self.main_xy(sim);
        let [vx, vy] = gym::xy_velocity(xy_before, xy, sim.dt());
        let healthy = self.is_healthy(sim);
        let forward_reward = self.p.forward_reward_weight * vx;
        let healthy_reward =
            gym::healthy_reward(self.version, healthy, self.p.terminate_when_unhealthy, self.p.healthy_reward);
        let ctrl_cost = gym::ctrl_cost(self.p.ctrl_cost_weight, action);
        let pays_contact = self.version == Version::V5 || self.p.contact_forces_in_obs;
        let contact_cost = if pays_contact { self.contact_cost() } else { 0.0 };
        let reward = forward_reward + healthy_reward - ctrl_cost - contact_cost;
        let mut info = Info::default();
        info.set("reward_forward", forward_reward);
        info.set("reward_survive", healthy_reward);
        info.set("x_velocity", vx);
        info.set("y_velocity", vy);
        let q = &sim.data.qpos;
        match self.version {
            Version::V4 => {
                info.set("reward_ctrl", if self.p.contact_forces_in_obs { -contact_cost } else { -ctrl_cost });
                gym::set_xy_info(&mut info, xy);
                info.set("forward_reward", forward_reward);
            }
            Version::V5 => {
                info.set("reward_ctrl", -ctrl_cost);
                info.set("reward_contact", -contact_cost);
                gym::set_xy_info(&mut info, [q[0], q[1]]);
            }
        }
        (reward, !healthy && self.p.terminate_when_unhealthy, info)
    }

    fn reward_is_state_function(&self) -> bool {
        false
    }
}
