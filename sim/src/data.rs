//! Simulation state and everything derived from it (MuJoCo's `mjData`). One `Data` per instance;
//! all buffers are sized at construction so stepping does not allocate.

use crate::model::Model;
use crate::spatial::{SpatialInertia, SV};
use nalgebra::{Matrix3, Vector3};

/// One contact between two geoms, in MuJoCo's convention (normal from geom1 to geom2).
#[derive(Debug, Clone, Copy)]
pub struct Contact {
    pub pair: usize,
    pub g1: usize,
    pub g2: usize,
    /// Signed distance between the surfaces (negative when penetrating).
    pub dist: f64,
    /// Midpoint between the surfaces, world.
    pub pos: Vector3<f64>,
    /// Rows: normal, tangent 1, tangent 2 (MuJoCo's contact frame).
    pub frame: Matrix3<f64>,
    pub includemargin: f64,
    /// First constraint row of this contact.
    pub efc_adr: usize,
    pub dim: usize,
}

/// Kinds of constraint rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    Limit,
    Contact,
}

/// Constraint rows of the current forward pass (MuJoCo's efc_* arrays).
#[derive(Debug, Clone, Default)]
pub struct Efc {
    pub n: usize,
    /// Row-major nefc x nv.
    pub j: Vec<f64>,
    pub kind: Vec<RowKind>,
    pub pos: Vec<f64>,
    pub margin: Vec<f64>,
    pub vel: Vec<f64>,
    pub aref: Vec<f64>,
    pub r: Vec<f64>,
    pub d: Vec<f64>,
    pub imp: Vec<f64>,
    pub force: Vec<f64>,
}

/// The mutable state of one simulation.
#[derive(Debug, Clone)]
pub struct Data {
    pub time: f64,
    pub qpos: Vec<f64>,
    pub qvel: Vec<f64>,
    pub ctrl: Vec<f64>,
    pub qacc: Vec<f64>,
    pub qacc_smooth: Vec<f64>,
    /// The last step's acceleration, where MuJoCo's solver starts the next (mjData's
    /// qacc_warmstart): kept by a set_state, as MuJoCo keeps it, zeroed by a reset.
    pub qacc_warmstart: Vec<f64>,
    pub qfrc_applied: Vec<f64>,
    pub qfrc_actuator: Vec<f64>,
    pub qfrc_passive: Vec<f64>,
    pub qfrc_bias: Vec<f64>,
    pub qfrc_constraint: Vec<f64>,
    /// Link frame origins and rotations, world.
    pub xpos: Vec<Vector3<f64>>,
    pub xmat: Vec<Matrix3<f64>>,
    /// Link centres of mass, world.
    pub xipos: Vec<Vector3<f64>>,
    /// Geom poses, world.
    pub geom_xpos: Vec<Vector3<f64>>,
    pub geom_xmat: Vec<Matrix3<f64>>,
    /// Motion subspace of each dof and its time derivative (world origin).
    pub cdof: Vec<SV>,
    pub cdof_dot: Vec<SV>,
    /// Twist of each link (world origin).
    pub lvel: Vec<SV>,
    pub linert: Vec<SpatialInertia>,
    pub crb: Vec<SpatialInertia>,
    /// Mass matrix (row-major nv x nv) and its Cholesky factor (lower, row-major).
    pub qm: Vec<f64>,
    pub qld: Vec<f64>,
    pub contacts: Vec<Contact>,
    pub efc: Efc,
    pub(crate) scratch: Scratch,
    /// The RK4 integrator's stages.
    pub(crate) rk4: crate::mujoco::integrate::Rk4Stages,
}

/// Work buffers.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    pub link_acc: Vec<SV>,
    pub link_f: Vec<SV>,
    pub nv_a: Vec<f64>,
    pub nv_b: Vec<f64>,
    pub nv_c: Vec<f64>,
    pub nv_d: Vec<f64>,
    pub h: Vec<f64>,
    pub hl: Vec<f64>,
    pub rows_a: Vec<f64>,
    pub rows_b: Vec<f64>,
    pub breaks: Vec<f64>,
    pub w: Vec<f64>,
    pub amat: Vec<f64>,
    pub gmat: Vec<f64>,
    /// PGS: the inverse diagonal of its dual's matrix (J M^-1 J' + R, in `amat`), and the forces
    /// of the sweep before and of the extrapolated point (momentum).
    pub arinv: Vec<f64>,
    pub force_prev: Vec<f64>,
    pub force_momentum: Vec<f64>,
    pub tvec: Vec<f64>,
    pub active: Vec<usize>,
    pub q0: Vec<f64>,
    pub qtmp: Vec<f64>,
    /// A contact point's translational Jacobian (3 x nv) while its rows are built.
    pub contact_jac: Vec<f64>,
}

impl Data {
    /// State at the model's reference pose (qpos0, zero velocity).
    pub fn new(m: &Model) -> Self {
        let nl = m.links.len();
        let nv = m.nv;
        let z = |n: usize| vec![0.0; n];
        let mut d = Data {
            time: 0.0,
            qpos: m.qpos0.clone(),
            qvel: z(nv),
            ctrl: z(m.nu()),
            qacc: z(nv),
            qacc_smooth: z(nv),
            qacc_warmstart: z(nv),
            qfrc_applied: z(nv),
            qfrc_actuator: z(nv),
            qfrc_passive: z(nv),
            qfrc_bias: z(nv),
            qfrc_constraint: z(nv),
            xpos: vec![Vector3::zeros(); nl],
            xmat: vec![Matrix3::identity(); nl],
            xipos: vec![Vector3::zeros(); nl],
            geom_xpos: vec![Vector3::zeros(); m.geoms.len()],
            geom_xmat: vec![Matrix3::identity(); m.geoms.len()],
            cdof: vec![SV::ZERO; nv],
            cdof_dot: vec![SV::ZERO; nv],
            lvel: vec![SV::ZERO; nl],
            linert: vec![SpatialInertia::default(); nl],
            crb: vec![SpatialInertia::default(); nl],
            qm: z(nv * nv),
            qld: z(nv * nv),
            contacts: Vec::with_capacity(64),
            efc: Efc::default(),
            scratch: Scratch::default(),
            rk4: crate::mujoco::integrate::Rk4Stages::new(m),
        };
        let s = &mut d.scratch;
        s.link_acc = vec![SV::ZERO; nl];
        s.link_f = vec![SV::ZERO; nl];
        s.nv_a = z(nv);
        s.nv_b = z(nv);
        s.nv_c = z(nv);
        s.nv_d = z(nv);
        s.h = z(nv * nv);
        s.hl = z(nv * nv);
        s.q0 = z(m.nq);
        s.qtmp = z(m.nq);
        s.contact_jac = z(3 * nv);
        d
    }
}
