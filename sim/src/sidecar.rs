//! The sidecar file beside each URDF (`<robot>.toml`): the MuJoCo semantics that URDF cannot
//! express (physics options, armature, damping, springs, soft-limit parameters, actuators, per-geom
//! contact parameters and the ground planes). `tools/mjcf_to_urdf.py` writes it from MuJoCo's
//! compiled model; its header comment documents each table.

use serde::Deserialize;

/// Top level of a sidecar file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sidecar {
    pub option: OptionSpec,
    #[serde(default)]
    pub joint: Vec<JointSpec>,
    #[serde(default)]
    pub actuator: Vec<ActuatorSpec>,
    #[serde(default)]
    pub geom: Vec<GeomSpec>,
    #[serde(default)]
    pub ground: Vec<GeomSpec>,
    #[serde(default)]
    pub rapier: RapierSpec,
}

/// How the rapier engine steps the model when the env's keywords do not say: its substeps per
/// timestep, its Gauss-Seidel sweeps per substep and its position integration ("euler" or
/// "trapezoid"), chosen per robot on the
/// replay grid of the committed traces (docs/measurements.md). Either may be left out: then the
/// integrator's default (`sim::rapier::default_substeps`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RapierSpec {
    pub substeps: Option<usize>,
    pub iterations: Option<usize>,
    pub positions: Option<String>,
    /// "substeps" (rapier's, the default) or "rk4" (MuJoCo's tableau, one substep per stage).
    pub stepping: Option<String>,
}

/// Physics options, as MuJoCo's `<option>` plus the env's default frame skip.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptionSpec {
    pub timestep: f64,
    pub integrator: String,
    pub frame_skip: usize,
    pub gravity: [f64; 3],
    #[serde(default)]
    pub density: f64,
    #[serde(default)]
    pub viscosity: f64,
    #[serde(default)]
    pub wind: [f64; 3],
    #[serde(default = "default_cone")]
    pub cone: String,
    #[serde(default = "one")]
    pub impratio: f64,
    #[serde(default = "hundred")]
    pub iterations: usize,
    #[serde(default = "tol")]
    pub tolerance: f64,
    #[serde(default = "newton")]
    pub solver: String,
}

/// Per-joint parameters, in MuJoCo's joint order (which is the qpos/qvel order).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    #[serde(default)]
    pub r#ref: f64,
    #[serde(default)]
    pub limited: bool,
    #[serde(default)]
    pub range: [f64; 2],
    #[serde(default)]
    pub armature: f64,
    #[serde(default)]
    pub damping: f64,
    #[serde(default)]
    pub frictionloss: f64,
    #[serde(default)]
    pub stiffness: f64,
    #[serde(default)]
    pub springref: f64,
    #[serde(default)]
    pub margin: f64,
    #[serde(default = "default_solref")]
    pub solref_limit: [f64; 2],
    #[serde(default = "default_solimp")]
    pub solimp_limit: [f64; 5],
}

/// A motor actuator: force = gear * clamp(ctrl, ctrlrange) on one joint.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSpec {
    pub name: String,
    pub joint: String,
    pub gear: f64,
    #[serde(default = "yes")]
    pub ctrllimited: bool,
    pub ctrlrange: [f64; 2],
}

/// Contact parameters of one collision geom (matched by name to a URDF `<collision>`), or a
/// ground plane (which also has `pos` and `quat`, its normal being the frame's z axis).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeomSpec {
    pub name: String,
    #[serde(default)]
    pub pos: [f64; 3],
    #[serde(default = "unit_quat")]
    pub quat: [f64; 4],
    #[serde(default = "default_friction")]
    pub friction: [f64; 3],
    #[serde(default = "three")]
    pub condim: usize,
    #[serde(default)]
    pub margin: f64,
    #[serde(default)]
    pub gap: f64,
    #[serde(default = "default_solref")]
    pub solref: [f64; 2],
    #[serde(default = "default_solimp")]
    pub solimp: [f64; 5],
    #[serde(default = "one")]
    pub solmix: f64,
    #[serde(default)]
    pub priority: i32,
    #[serde(default = "one_u32")]
    pub contype: u32,
    #[serde(default = "one_u32")]
    pub conaffinity: u32,
}

fn default_cone() -> String {
    "pyramidal".into()
}
fn newton() -> String {
    "newton".into()
}
fn one() -> f64 {
    1.0
}
fn one_u32() -> u32 {
    1
}
fn hundred() -> usize {
    100
}
fn three() -> usize {
    3
}
fn tol() -> f64 {
    1e-8
}
fn yes() -> bool {
    true
}
fn unit_quat() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}
/// MuJoCo's default `solref`.
pub fn default_solref() -> [f64; 2] {
    [0.02, 1.0]
}
/// MuJoCo's default `solimp`.
pub fn default_solimp() -> [f64; 5] {
    [0.9, 0.95, 0.001, 0.5, 2.0]
}
fn default_friction() -> [f64; 3] {
    [1.0, 0.005, 0.0001]
}
