//! Humanoid-v4 and Humanoid-v5, as Gymnasium 1.4.0's `humanoid_v4.py` / `humanoid_v5.py` define them.
//!
//! A 3D biped: torso on a free joint, abdomen, hips, knees, shoulders, elbows (17 motors, ctrl in
//! [-0.4, 0.4]); several hinges per body at offset anchors (chains of 1-dof joints in our URDF).
//! MuJoCo 0.003 s x frame_skip 5, RK4, PGS solver. Its two fixed tendons exert no force.
//!
//! | obs | qpos[2..] (22), qvel (23), cinert (10/body), cvel (6/body), qfrc_actuator, cfrc_ext (6/body) |
//! | dims | v4: all 14 bodies and all 23 dofs: 376; v5: bodies 1.. and dofs 6..: 348, each part switchable |
//! | reward | forward_reward_weight * dx/dt of the mass centre + healthy_reward - ctrl_cost_weight*|ctrl|^2 (- v5 contact cost) |
//! | contact cost (v5; v4 only with our extension key `contact_cost_weight`, default 0) | clip(contact_cost_weight * sum(cfrc_ext^2), contact_cost_range) |
//! | healthy | healthy_z_range.0 < qpos[2] < healthy_z_range.1 (open) |
//! | reset | qpos0 + U(-s, s), U(-s, s) velocities, s = reset_noise_scale |
//!
//! The mass centre is sum(body_mass * xipos) / sum(body_mass), and cinert/cvel/qfrc_actuator/
//! cfrc_ext are read from the simulation data: after an RK4 step MuJoCo leaves them at the last
//! Runge-Kutta stage, and so do we. cfrc_ext is zero after a reset and kept by `set_state`. v4
//! pays the healthy reward while `terminate_when_unhealthy` even when unhealthy (its known bug).
//! Gymnasium's `tendon_length`/`tendon_velocity` info entries are not provided (no force acts
//! through those tendons).

use crate::env::{BoxSpace, Env, EnvError, Info, ObsBlock, StepOutcome};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::{load_model, Version};
use sim::derived::{self, Derived};

/// Keyword parameters and their defaults (v5 adds the contact cost and the obs switches).
#[derive(Debug, Clone)]
pub struct HumanoidParams {
    pub frame_skip: usize,
    pub forward_reward_weight: f64,
    pub ctrl_cost_weight: f64,
    pub contact_cost_weight: f64,
    pub contact_cost_range: (f64, f64),
    pub healthy_reward: f64,
    pub terminate_when_unhealthy: bool,
    pub healthy_z_range: (f64, f64),
    pub reset_noise_scale: f64,
    pub exclude_current_positions_from_observation: bool,
    pub include_cinert_in_observation: bool,
    pub include_cvel_in_observation: bool,
    pub include_qfrc_actuator_in_observation: bool,
    pub include_cfrc_ext_in_observation: bool,
}

impl Default for HumanoidParams {
    fn default() -> Self {
        HumanoidParams {
            frame_skip: 5,
            forward_reward_weight: 1.25,
            ctrl_cost_weight: 0.1,
            contact_cost_weight: 5e-7,
            contact_cost_range: (f64::NEG_INFINITY, 10.0),
            healthy_reward: 5.0,
            terminate_when_unhealthy: true,
            healthy_z_range: (1.0, 2.0),
            reset_noise_scale: 1e-2,
            exclude_current_positions_from_observation: true,
            include_cinert_in_observation: true,
            include_cvel_in_observation: true,
            include_qfrc_actuator_in_observation: true,
            include_cfrc_ext_in_observation: true,
        }
    }
}

/// The Humanoid task.
#[derive(Clone)]
pub struct Humanoid {
    id: String,
    version: Version,
    p: HumanoidParams,
    base: MujocoEnv,
    /// Work buffers of the derived quantities (obs() recomputes cinert/cvel from `&self`).
    derived: std::cell::RefCell<Derived>,
    cfrc_ext: Vec<[f64; 6]>,
    total_mass: f64,
}

impl Humanoid {
    pub fn new(version: Version, kwargs: &serde_json::Map<String, serde_json::Value>) -> Result<Self, EnvError> {
        let id = format!("Humanoid-{}", version.suffix());
        let d = HumanoidParams::default();
        let mut k = Kwargs::new(&id, kwargs);
        let mut p = d.clone();
        let mut xml = None;
        p.forward_reward_weight = k.f64("forward_reward_weight", d.forward_reward_weight)?;
        p.ctrl_cost_weight = k.f64("ctrl_cost_weight", d.ctrl_cost_weight)?;
        p.healthy_reward = k.f64("healthy_reward", d.healthy_reward)?;
        p.terminate_when_unhealthy = k.bool("terminate_when_unhealthy", d.terminate_when_unhealthy)?;
        p.healthy_z_range = k.range("healthy_z_range", d.healthy_z_range)?;
        p.reset_noise_scale = k.f64("reset_noise_scale", d.reset_noise_scale)?;
        p.exclude_current_positions_from_observation =
            k.bool("exclude_current_positions_from_observation", d.exclude_current_positions_from_observation)?;
        if version == Version::V4 {
            // Not Gymnasium's v4 keys: our extension so that Humanoid-v3 (v4 plus a contact cost)
            // is `Humanoid-v4` with {"contact_cost_weight": 5e-7}. Default 0 keeps v4 as it is.
            p.contact_cost_weight = k.f64("contact_cost_weight", 0.0)?;
            p.contact_cost_range = k.range("contact_cost_range", d.contact_cost_range)?;
        }
        if version == Version::V5 {
            xml = k.string("xml_file")?;
            k.ignore("default_camera_config");
            p.frame_skip = k.usize("frame_skip", d.frame_skip)?;
            p.contact_cost_weight = k.f64("contact_cost_weight", d.contact_cost_weight)?;
            p.contact_cost_range = k.range("contact_cost_range", d.contact_cost_range)?;
            p.include_cinert_in_observation = k.bool("include_cinert_in_observation", true)?;
            p.include_cvel_in_observation = k.bool("include_cvel_in_observation", true)?;
            p.include_qfrc_actuator_in_observation = k.bool("include_qfrc_actuator_in_observation", true)?;
            p.include_cfrc_ext_in_observation = k.bool("include_cfrc_ext_in_observation", true)?;
        }
        k.ignore("render_mode");
        let engine = k.engine_options()?;
        k.finish()?;
        let model = load_model(&id, "humanoid", xml.as_deref())?;
        let total_mass = model.bodies.iter().map(|b| b.mass).sum();
        let derived = std::cell::RefCell::new(Derived::new(&model));
        let nb = model.bodies.len();
        let base = MujocoEnv::new(model, p.frame_skip, engine)?;
        let h = Humanoid { id, version, p, base, derived, cfrc_ext: vec![[0.0; 6]; nb], total_mass };
        Ok(h)
    }

    pub fn params(&self) -> &HumanoidParams {
        &self.p
    }

    /// Gymnasium's `mass_center`: mass-weighted xipos, x and y.
    fn mass_center(&self) -> [f64; 2] {
        let m = &self.base.model;
        let mut c = [0.0; 2];
        for b in &m.bodies {
            let x = self.base.data.xipos[b.link];
            c[0] += b.mass * x.x;
            c[1] += b.mass * x.y;
        }
        [c[0] / self.total_mass, c[1] / self.total_mass]
    }

    fn is_healthy(&self) -> bool {
        let z = self.base.data.qpos[2];
        self.p.healthy_z_range.0 < z && z < self.p.healthy_z_range.1
    }

    fn reward(&self, before: [f64; 2], action: &[f64]) -> (f64, bool, Info) {
        let after = self.mass_center();
        let dt = self.base.dt();
        let (vx, vy) = ((after[0] - before[0]) / dt, (after[1] - before[1]) / dt);
        let healthy = self.is_healthy();
        let forward_reward = self.p.forward_reward_weight * vx;
        let healthy_reward = match self.version {
            Version::V4 => f64::from(u8::from(healthy || self.p.terminate_when_unhealthy)) * self.p.healthy_reward,
            Version::V5 => f64::from(u8::from(healthy)) * self.p.healthy_reward,
        };
        // Gymnasium charges data.ctrl, which holds the action as given (MuJoCo clamps internally).
        let ctrl_cost = self.p.ctrl_cost_weight * action.iter().map(|a| a * a).sum::<f64>();
        let contact_cost = if self.p.contact_cost_weight == 0.0 {
            0.0
        } else {
            let s: f64 = self.cfrc_ext.iter().flatten().map(|x| x * x).sum();
            (self.p.contact_cost_weight * s).clamp(self.p.contact_cost_range.0, self.p.contact_cost_range.1)
        };
        let reward = forward_reward + healthy_reward - ctrl_cost - contact_cost;
        let mut info = Info::default();
        let q = &self.base.data.qpos;
        info.set("x_velocity", vx);
        info.set("y_velocity", vy);
        match self.version {
            Version::V4 => {
                info.set("reward_linvel", forward_reward);
                info.set("reward_quadctrl", -ctrl_cost);
                info.set("reward_alive", healthy_reward);
                info.set("x_position", after[0]);
                info.set("y_position", after[1]);
                info.set("distance_from_origin", after[0].hypot(after[1]));
                info.set("forward_reward", forward_reward);
            }
            Version::V5 => {
                info.set("reward_survive", healthy_reward);
                info.set("reward_forward", forward_reward);
                info.set("reward_ctrl", -ctrl_cost);
                info.set("reward_contact", -contact_cost);
                info.set("x_position", q[0]);
                info.set("y_position", q[1]);
                info.set("distance_from_origin", q[0].hypot(q[1]));
            }
        }
        (reward, !healthy && self.p.terminate_when_unhealthy, info)
    }

    fn parts(&self) -> (usize, usize) {
        // (first body, first dof) of the per-body and per-dof observation parts.
        match self.version {
            Version::V4 => (0, 0),
            Version::V5 => (1, 6),
        }
    }
}

impl Env for Humanoid {
    crate::mujoco_env_plumbing!();

    fn observation_space(&self) -> BoxSpace {
        let m = &self.base.model;
        let (b0, d0) = self.parts();
        let nb = m.bodies.len() - b0;
        let mut n = m.nq + m.nv - if self.p.exclude_current_positions_from_observation { 2 } else { 0 };
        n += 10 * nb * usize::from(self.p.include_cinert_in_observation);
        n += 6 * nb * usize::from(self.p.include_cvel_in_observation);
        n += (m.nv - d0) * usize::from(self.p.include_qfrc_actuator_in_observation);
        n += 6 * nb * usize::from(self.p.include_cfrc_ext_in_observation);
        BoxSpace::unbounded(n)
    }
    fn write_obs(&self, o: &mut Vec<f64>) {
        let d = &self.base.data;
        let (b0, d0) = self.parts();
        let skip = if self.p.exclude_current_positions_from_observation { 2 } else { 0 };
        o.clear();
        o.extend(d.qpos[skip..].iter().chain(d.qvel.iter()));
        // cinert and cvel of the data's current kinematics (after a step: the last RK stage).
        let mut der = self.derived.borrow_mut();
        derived::subtree_com(&self.base.model, d, &mut der);
        derived::com_inertia_velocity(&self.base.model, d, &mut der);
        if self.p.include_cinert_in_observation {
            o.extend(der.cinert[b0..].iter().flatten());
        }
        if self.p.include_cvel_in_observation {
            o.extend(der.cvel[b0..].iter().flatten());
        }
        if self.p.include_qfrc_actuator_in_observation {
            o.extend(&d.qfrc_actuator[d0..]);
        }
        if self.p.include_cfrc_ext_in_observation {
            o.extend(self.cfrc_ext[b0..].iter().flatten());
        }
    }
    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info) {
        let (qpos, _) = self.base.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Uniform);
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
        let before = self.mass_center();
        let stable = self.base.do_simulation(action)?;
        // Gymnasium calls mj_rnePostConstraint after stepping: cfrc_ext of the last RK stage.
        let mut der = self.derived.borrow_mut();
        self.base.external_forces(&mut der);
        self.cfrc_ext.copy_from_slice(&der.cfrc_ext);
        drop(der);
        Ok(crate::assemble_step(self, self.reward(before, action), stable, obs))
    }
    /// Evaluates with the mass centre of `prev_qpos` (what a step started from `set_state` sees).
    fn evaluate(&self, prev_qpos: &[f64], action: &[f64]) -> (f64, bool, Info) {
        let m = &self.base.model;
        let mut d = sim::Data::new(m);
        d.qpos.copy_from_slice(prev_qpos);
        sim::kinematics::positions(m, &mut d);
        let mut c = [0.0; 2];
        for b in &m.bodies {
            c[0] += b.mass * d.xipos[b.link].x;
            c[1] += b.mass * d.xipos[b.link].y;
        }
        self.reward([c[0] / self.total_mass, c[1] / self.total_mass], action)
    }
    fn obs_blocks(&self) -> Vec<ObsBlock> {
        let m = &self.base.model;
        let (b0, d0) = self.parts();
        let nb = m.bodies.len() - b0;
        let skip = if self.p.exclude_current_positions_from_observation { 2 } else { 0 };
        let block = |name, len, state_function| ObsBlock { name, len, state_function };
        let mut v = vec![block("qpos", m.nq - skip, true), block("qvel", m.nv, true)];
        let p = &self.p;
        for (on, name, len) in [
            (p.include_cinert_in_observation, "cinert", 10 * nb),
            (p.include_cvel_in_observation, "cvel", 6 * nb),
            (p.include_qfrc_actuator_in_observation, "qfrc_actuator", m.nv - d0),
            (p.include_cfrc_ext_in_observation, "cfrc_ext", 6 * nb),
        ] {
            if on {
                v.push(block(name, len, false));
            }
        }
        v
    }
    fn reward_is_state_function(&self) -> bool {
        false
    }
}
