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

use crate::assets::load_model;
use crate::env::{EnvError, Info, ObsBlock};
use crate::gym::{self, ContactForces, Version};
use crate::kwargs::Kwargs;
use crate::mujoco_env::{MujocoEnv, VelocityNoise};
use crate::task::Task;
use serde_json::{Map, Value};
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
    id: &'static str,
    version: Version,
    p: HumanoidParams,
    /// Work buffers of cinert and cvel (`write_obs` computes them from `&self`).
    derived: std::cell::RefCell<Derived>,
    contact: ContactForces,
    total_mass: f64,
}

impl Humanoid {
    pub fn params(&self) -> &HumanoidParams {
        &self.p
    }

    /// Gymnasium's `mass_center`: mass-weighted xipos, x and y.
    fn mass_center(&self, m: &sim::Model, xipos: &[nalgebra::Vector3<f64>]) -> [f64; 2] {
        let mut c = [0.0; 2];
        for b in &m.bodies {
            let x = xipos[b.link];
            c[0] += b.mass * x.x;
            c[1] += b.mass * x.y;
        }
        [c[0] / self.total_mass, c[1] / self.total_mass]
    }

    fn is_healthy(&self, sim: &MujocoEnv) -> bool {
        let z = sim.data.qpos[2];
        self.p.healthy_z_range.0 < z && z < self.p.healthy_z_range.1
    }

    /// Leading qpos entries left out of the observation (x and y).
    fn skipped(&self) -> usize {
        if self.p.exclude_current_positions_from_observation {
            2
        } else {
            0
        }
    }

    /// (first body, first dof) of the per-body and per-dof observation parts.
    fn parts(&self) -> (usize, usize) {
        match self.version {
            Version::V4 => (0, 0),
            Version::V5 => (1, 6),
        }
    }
}

impl Task for Humanoid {
    /// The mass centre's (x, y).
    type Before = [f64; 2];

    fn from_kwargs(
        id: &'static str,
        version: Version,
        kwargs: &Map<String, Value>,
    ) -> Result<(Self, MujocoEnv), EnvError> {
        let d = HumanoidParams::default();
        let mut k = Kwargs::new(id, kwargs);
        let mut p = d.clone();
        let mut xml = None;
        p.forward_reward_weight = k.f64("forward_reward_weight", d.forward_reward_weight)?;
        p.ctrl_cost_weight = k.f64("ctrl_cost_weight", d.ctrl_cost_weight)?;
        p.healthy_reward = k.f64("healthy_reward", d.healthy_reward)?;
        p.terminate_when_unhealthy = k.bool("terminate_when_unhealthy", d.terminate_when_unhealthy)?;
        p.healthy_z_range = k.range("healthy_z_range", d.healthy_z_range)?;
        p.reset_noise_scale = k.noise_scale("reset_noise_scale", d.reset_noise_scale)?;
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
        let engine = k.engine_and_finish()?;
        let model = load_model(id, "humanoid", xml.as_deref())?;
        let total_mass = model.bodies.iter().map(|b| b.mass).sum();
        let (derived, contact) = (std::cell::RefCell::new(Derived::new(&model)), ContactForces::new(&model));
        let sim = MujocoEnv::new(model, p.frame_skip, engine)?;
        Ok((Humanoid { id, version, p, derived, contact, total_mass }, sim))
    }

    fn id(&self) -> &str {
        self.id
    }

    fn obs_blocks(&self, sim: &MujocoEnv) -> Vec<ObsBlock> {
        let m = &sim.model;
        let (b0, d0) = self.parts();
        let nb = m.bodies.len() - b0;
        let mut v = gym::qpos_qvel_blocks(sim, self.skipped());
        let p = &self.p;
        for (on, name, len) in [
            (p.include_cinert_in_observation, "cinert", 10 * nb),
            (p.include_cvel_in_observation, "cvel", 6 * nb),
            (p.include_qfrc_actuator_in_observation, "qfrc_actuator", m.nv - d0),
            (p.include_cfrc_ext_in_observation, "cfrc_ext", 6 * nb),
        ] {
            if on {
                v.push(ObsBlock { name, len, state_function: false });
            }
        }
        v
    }

    fn write_obs(&self, sim: &MujocoEnv, o: &mut Vec<f64>) {
        let d = &sim.data;
        let (b0, d0) = self.parts();
        gym::write_qpos_qvel(sim, self.skipped(), f64::INFINITY, o);
        // cinert and cvel of the data's current kinematics (after a step: the last RK stage).
        let mut der = self.derived.borrow_mut();
        derived::subtree_com(&sim.model, d, &mut der);
        derived::com_inertia_velocity(&sim.model, d, &mut der);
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
            o.extend(self.contact.cfrc_ext()[b0..].iter().flatten());
        }
    }

    fn reset(&mut self, sim: &mut MujocoEnv, seed: Option<u64>) -> Info {
        let (qpos, _) = sim.reset_model(seed, self.p.reset_noise_scale, VelocityNoise::Uniform);
        self.contact.clear();
        gym::xy_reset_info(self.version, &qpos)
    }

    /// The mass centre of the kinematics of `qpos` (what a step started from `set_state` sees).
    fn before_from_qpos(&self, sim: &MujocoEnv, qpos: &[f64]) -> [f64; 2] {
        let m = &sim.model;
        let mut d = sim::Data::new(m);
        d.qpos.copy_from_slice(qpos);
        sim::kinematics::positions(m, &mut d);
        self.mass_center(m, &d.xipos)
    }

    /// The reward reads the mass centre before and after the step as MuJoCo's data holds it
    /// (after an RK4 step, that of its last stage).
    fn before_step(&self, sim: &MujocoEnv) -> [f64; 2] {
        self.mass_center(&sim.model, &sim.data.xipos)
    }

    fn after_simulate(&mut self, sim: &MujocoEnv) {
        self.contact.after_step(sim);
    }

    fn reward(&self, sim: &MujocoEnv, before: [f64; 2], action: &[f64]) -> (f64, bool, Info) {
        let after = self.mass_center(&sim.model, &sim.data.xipos);
        let [vx, vy] = gym::xy_velocity(before, after, sim.dt());
        let healthy = self.is_healthy(sim);
        let forward_reward = self.p.forward_reward_weight * vx;
        let healthy_reward =
            gym::healthy_reward(self.version, healthy, self.p.terminate_when_unhealthy, self.p.healthy_reward);
        // Gymnasium charges data.ctrl, which holds the action as given (MuJoCo clamps internally).
        let ctrl_cost = gym::ctrl_cost(self.p.ctrl_cost_weight, action);
        let contact_cost = if self.p.contact_cost_weight == 0.0 {
            0.0
        } else {
            let s: f64 = self.contact.cfrc_ext().iter().flatten().map(|x| x * x).sum();
            (self.p.contact_cost_weight * s).clamp(self.p.contact_cost_range.0, self.p.contact_cost_range.1)
        };
        let reward = forward_reward + healthy_reward - ctrl_cost - contact_cost;
        let mut info = Info::default();
        let q = &sim.data.qpos;
        info.set("x_velocity", vx);
        info.set("y_velocity", vy);
        match self.version {
            Version::V4 => {
                info.set("reward_linvel", forward_reward);
                info.set("reward_quadctrl", -ctrl_cost);
                info.set("reward_alive", healthy_reward);
                gym::set_xy_info(&mut info, after);
                info.set("forward_reward", forward_reward);
            }
            Version::V5 => {
                info.set("reward_survive", healthy_reward);
                info.set("reward_forward", forward_reward);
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
