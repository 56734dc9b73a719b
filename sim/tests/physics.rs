//! Physics unit tests on small hand-written models with analytic answers.

use sim::mujoco::{forward, set_state, step};
use sim::{Data, Model};

const HEADER: &str = "[option]\ntimestep = 0.001\nintegrator = \"rk4\"\nframe_skip = 1\ngravity = [0.0, 0.0, -9.81]\n";

fn joint(name: &str, kind: &str, extra: &str) -> String {
    format!("[[joint]]\nname = \"{name}\"\ntype = \"{kind}\"\n{extra}\n")
}

fn link(name: &str, mass: f64, com: [f64; 3], i: [f64; 3]) -> String {
    format!(
        "<link name=\"{name}\"><inertial><origin xyz=\"{} {} {}\" rpy=\"0 0 0\"/><mass value=\"{mass}\"/>\
         <inertia ixx=\"{}\" iyy=\"{}\" izz=\"{}\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>",
        com[0], com[1], com[2], i[0], i[1], i[2]
    )
}

fn model(body: &str, sidecar: &str) -> Model {
    let urdf = format!("<robot name=\"t\"><link name=\"world\"/>{body}</robot>");
    sim::compile::urdf_str(&urdf, sidecar, "test").expect("test model builds")
}

/// One body on a free joint, 10 m up, no ground.
fn free_body() -> Model {
    let body = format!(
        "<joint name=\"root\" type=\"floating\"><parent link=\"world\"/><child link=\"ball\"/><origin xyz=\"0 0 10\" rpy=\"0 0 0\"/></joint>{}",
        link("ball", 2.0, [0.0; 3], [0.1, 0.2, 0.3])
    );
    model(&body, &format!("{HEADER}{}", joint("root", "free", "")))
}

/// A pendulum: hinge about y at the origin, point-like bob at distance `l` along `bob_dir`.
fn pendulum(l: f64, bob_dir: [f64; 3], limit: Option<(f64, f64)>, damping: f64) -> Model {
    let (lim_urdf, lim_side) = match limit {
        Some((lo, hi)) => (
            format!("<limit lower=\"{lo}\" upper=\"{hi}\" effort=\"0\" velocity=\"0\"/>"),
            format!("limited = true\nrange = [{lo}, {hi}]\n"),
        ),
        None => (String::new(), String::new()),
    };
    let kind = if limit.is_some() { "revolute" } else { "continuous" };
    let body = format!(
        "<joint name=\"hinge\" type=\"{kind}\"><parent link=\"world\"/><child link=\"pole\"/><origin xyz=\"0 0 2\" rpy=\"0 0 0\"/><axis xyz=\"0 1 0\"/>{lim_urdf}</joint>{}",
        link("pole", 1.0, [bob_dir[0] * l, bob_dir[1] * l, bob_dir[2] * l], [1e-4, 1e-4, 1e-4])
    );
    model(&body, &format!("{HEADER}{}", joint("hinge", "hinge", &format!("{lim_side}damping = {damping}"))))
}

#[test]
fn free_fall_matches_the_analytic_trajectory() {
    let m = free_body();
    let mut d = Data::new(&m);
    // Spin about a principal axis and drift sideways: both must stay constant.
    set_state(&m, &mut d, &[0.0, 0.0, 10.0, 1.0, 0.0, 0.0, 0.0], &[0.5, -0.25, 0.0, 0.0, 0.0, 3.0]).unwrap();
    for _ in 0..1000 {
        step(&m, &mut d);
    }
    let t = 1.0;
    assert!((d.qpos[2] - (10.0 - 0.5 * 9.81 * t * t)).abs() < 1e-9, "z = {}", d.qpos[2]);
    assert!((d.qvel[2] + 9.81 * t).abs() < 1e-9, "vz = {}", d.qvel[2]);
    assert!((d.qpos[0] - 0.5).abs() < 1e-9 && (d.qpos[1] + 0.25).abs() < 1e-9);
    assert!((d.qvel[5] - 3.0).abs() < 1e-9, "spin changed: {}", d.qvel[5]);
    // Rotated by 3 rad about z: quaternion (cos 1.5, 0, 0, sin 1.5).
    assert!(
        (d.qpos[3] - 1.5f64.cos()).abs() < 1e-9 && (d.qpos[6] - 1.5f64.sin()).abs() < 1e-9,
        "quat {:?}",
        &d.qpos[3..]
    );
}

#[test]
fn free_joint_velocity_is_of_the_body_origin() {
    // A body whose com is 0.2 m off its origin, without gravity. MuJoCo's free-joint linear
    // velocity is that of the body origin (world frame): giving the origin v = -w x r_com makes
    // the com velocity zero, so the com must stay put while the body spins about it.
    let body = format!(
        "<joint name=\"root\" type=\"floating\"><parent link=\"world\"/><child link=\"b\"/><origin xyz=\"0 0 0\" rpy=\"0 0 0\"/></joint>{}",
        link("b", 1.0, [0.2, 0.0, 0.0], [0.01, 0.01, 0.01])
    );
    let side = HEADER.replace("[0.0, 0.0, -9.81]", "[0.0, 0.0, 0.0]") + &joint("root", "free", "");
    let m = model(&body, &side);
    let mut d = Data::new(&m);
    // Spin about z at 2 rad/s with the com at rest: the origin moves with v = -w x r_com.
    let w = 2.0;
    set_state(&m, &mut d, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], &[0.0, -w * 0.2, 0.0, 0.0, 0.0, w]).unwrap();
    let com0 = d.xipos[1];
    for _ in 0..500 {
        step(&m, &mut d);
    }
    forward(&m, &mut d);
    assert!((d.xipos[1] - com0).norm() < 1e-9, "com drifted to {:?}", d.xipos[1]);
    assert!((d.qvel[5] - w).abs() < 1e-9);
}

#[test]
fn pendulum_period_matches_small_angle_theory() {
    let l = 0.5;
    let m = pendulum(l, [0.0, 0.0, -1.0], None, 0.0);
    let mut d = Data::new(&m);
    let theta0 = 0.02;
    set_state(&m, &mut d, &[theta0], &[0.0]).unwrap();
    let inertia = 1.0 * l * l + 1e-4;
    let t_theory = 2.0 * std::f64::consts::PI * (inertia / (1.0 * 9.81 * l)).sqrt() * (1.0 + theta0 * theta0 / 16.0);
    let mut crossings = vec![];
    let mut prev = d.qpos[0];
    for i in 0..5000 {
        step(&m, &mut d);
        let q = d.qpos[0];
        if prev > 0.0 && q <= 0.0 {
            crossings.push(i as f64 * 0.001 + 0.001 * prev / (prev - q));
        }
        prev = q;
    }
    assert!(crossings.len() >= 3, "no oscillation: {crossings:?}");
    let period = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    assert!((period / t_theory - 1.0).abs() < 1e-4, "period {period}, theory {t_theory}");
}

#[test]
fn double_pendulum_conserves_energy() {
    let body = format!(
        "<joint name=\"j1\" type=\"continuous\"><parent link=\"world\"/><child link=\"a\"/><origin xyz=\"0 0 3\" rpy=\"0 0 0\"/><axis xyz=\"0 1 0\"/></joint>{}\
         <joint name=\"j2\" type=\"continuous\"><parent link=\"a\"/><child link=\"b\"/><origin xyz=\"0.6 0 0\" rpy=\"0.3 0 0\"/><axis xyz=\"0 1 0.2\"/></joint>{}",
        link("a", 1.5, [0.3, 0.0, 0.05], [0.02, 0.05, 0.04]),
        link("b", 0.7, [0.25, 0.02, 0.0], [0.01, 0.03, 0.02])
    );
    let m = model(&body, &format!("{HEADER}{}{}", joint("j1", "hinge", ""), joint("j2", "hinge", "")));
    let mut d = Data::new(&m);
    set_state(&m, &mut d, &[0.7, -1.2], &[2.0, -3.0]).unwrap();
    let energy = |d: &Data| {
        let nv = m.nv;
        let mut ke = 0.0;
        for i in 0..nv {
            for k in 0..nv {
                ke += 0.5 * d.qvel[i] * d.qm[i * nv + k] * d.qvel[k];
            }
        }
        let pe: f64 = m.links.iter().enumerate().map(|(n, l)| l.mass * 9.81 * d.xipos[n].z).sum();
        ke + pe
    };
    let e0 = energy(&d);
    let mut worst: f64 = 0.0;
    for _ in 0..2000 {
        step(&m, &mut d);
        forward(&m, &mut d);
        worst = worst.max((energy(&d) - e0).abs());
    }
    assert!(worst / e0.abs() < 1e-7, "energy drift {worst} of {e0}");
}

#[test]
fn motor_torque_has_the_gear_sign_and_clamp() {
    // Hinge about the gravity axis, so only the motor acts.
    let body = format!(
        "<joint name=\"hinge\" type=\"continuous\"><parent link=\"world\"/><child link=\"disk\"/><origin xyz=\"0 0 0\" rpy=\"0 0 0\"/><axis xyz=\"0 0 1\"/></joint>{}",
        link("disk", 2.0, [0.0; 3], [0.1, 0.1, 0.3])
    );
    let side = format!(
        "{HEADER}{}[[actuator]]\nname = \"m\"\njoint = \"hinge\"\ngear = 5.0\nctrlrange = [-1.0, 1.0]\n",
        joint("hinge", "hinge", "armature = 0.2")
    );
    let m = model(&body, &side);
    let mut d = Data::new(&m);
    for (ctrl, expect) in [(0.5, 2.5 / 0.5), (-0.2, -1.0 / 0.5), (3.0, 5.0 / 0.5), (-7.0, -5.0 / 0.5)] {
        d.ctrl[0] = ctrl;
        forward(&m, &mut d);
        assert!((d.qfrc_actuator[0] - 5.0 * ctrl.clamp(-1.0, 1.0)).abs() < 1e-12);
        assert!((d.qacc[0] - expect).abs() < 1e-9, "ctrl {ctrl}: qacc {} want {expect}", d.qacc[0]);
    }
}

#[test]
fn joint_limit_holds_against_gravity() {
    // Bob along +x: gravity turns it to positive angles about y, into the upper limit 0.3.
    let m = pendulum(0.5, [1.0, 0.0, 0.0], Some((-0.3, 0.3)), 0.5);
    let mut d = Data::new(&m);
    set_state(&m, &mut d, &[0.0], &[0.0]).unwrap();
    let mut max_q: f64 = 0.0;
    for _ in 0..3000 {
        step(&m, &mut d);
        max_q = max_q.max(d.qpos[0]);
    }
    assert!(d.qpos[0] > 0.29 && d.qpos[0] < 0.301, "rest angle {}", d.qpos[0]);
    assert!(max_q < 0.33, "overshoot to {max_q}");
    assert!(d.qvel[0].abs() < 1e-3, "still moving: {}", d.qvel[0]);
    // Without the limit the same pendulum swings far past it.
    let free = pendulum(0.5, [1.0, 0.0, 0.0], None, 0.5);
    let mut d2 = Data::new(&free);
    set_state(&free, &mut d2, &[0.0], &[0.0]).unwrap();
    for _ in 0..500 {
        step(&free, &mut d2);
    }
    assert!(d2.qpos[0] > 1.0, "unlimited pendulum at {}", d2.qpos[0]);
}

#[test]
fn set_state_round_trips_exactly() {
    let m = free_body();
    let mut d = Data::new(&m);
    let q = [0.1, -2.0, 3.3, 0.5, 0.5, -0.5, 0.5];
    let v = [1.0, 2.0, -3.0, 0.1, 0.2, 0.3];
    set_state(&m, &mut d, &q, &v).unwrap();
    assert_eq!(d.qpos, q);
    assert_eq!(d.qvel, v);
    assert!(set_state(&m, &mut d, &q[..6], &v).is_err());
    assert!(set_state(&m, &mut d, &q, &[f64::NAN; 6]).is_err());
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_bias_is_gravity_at_rest() {
    let m = pendulum(0.5, [0.6, 0.0, -0.8], None, 0.0);
    let mut d = Data::new(&m);
    set_state(&m, &mut d, &[0.0], &[0.0]).unwrap();
    // Gravity torque about y of a bob at (0.3, 0, -0.4): tau_y = (r x F)_y = z*Fx - x*Fz = 0.3*9.81.
    assert!((d.qfrc_bias[0] - (-(0.3 * 9.81))).abs() < 1e-12, "bias {}", d.qfrc_bias[0]);
    assert!((d.qm[0] - (0.25 + 1e-4)).abs() < 1e-12, "M {}", d.qm[0]);
}

/// The sidecar's option.solver is MuJoCo's choice, recorded (default newton); a name MuJoCo does
/// not have is an error naming the field.
#[test]
fn sidecar_solver_is_read_and_checked() {
    let body = format!(
        "<joint name=\"root\" type=\"floating\"><parent link=\"world\"/><child link=\"ball\"/><origin xyz=\"0 0 1\" rpy=\"0 0 0\"/></joint>{}",
        link("ball", 1.0, [0.0; 3], [0.1, 0.1, 0.1])
    );
    let urdf = format!("<robot name=\"t\"><link name=\"world\"/>{body}</robot>");
    let side = |solver: &str| format!("{HEADER}{solver}{}", joint("root", "free", ""));
    let m = sim::compile::urdf_str(&urdf, &side(""), "test").unwrap();
    assert_eq!(m.opt.solver, sim::model::Solver::Newton);
    let m = sim::compile::urdf_str(&urdf, &side("solver = \"PGS\"\n"), "test").unwrap();
    assert_eq!(m.opt.solver, sim::model::Solver::Pgs);
    let e = sim::compile::urdf_str(&urdf, &side("solver = \"gauss\"\n"), "test").unwrap_err().to_string();
    assert!(e.contains("option.solver") && e.contains("gauss"), "{e}");
}

/// The sidecar's `[rapier]` table gives the rapier engine's defaults for the robot: read when
/// present, absent otherwise (the integrator's default then), and a value that does not exist
/// is an error naming the field.
#[test]
fn sidecar_rapier_table_is_read_and_checked() {
    let body = format!(
        "<joint name=\"root\" type=\"floating\"><parent link=\"world\"/><child link=\"ball\"/><origin xyz=\"0 0 1\" rpy=\"0 0 0\"/></joint>{}",
        link("ball", 1.0, [0.0; 3], [0.1, 0.1, 0.1])
    );
    let urdf = format!("<robot name=\"t\"><link name=\"world\"/>{body}</robot>");
    let side = |rapier: &str| format!("{HEADER}\n{rapier}\n{}", joint("root", "free", ""));
    let m = sim::compile::urdf_str(&urdf, &side(""), "test").unwrap();
    assert!(m.rapier.substeps.is_none() && m.rapier.positions.is_none());
    assert_eq!(sim::rapier::default_substeps(&m), 16, "RK4's default without the table");
    assert_eq!(sim::rapier::default_positions(&m), sim::Positions::Euler);
    let m = sim::compile::urdf_str(&urdf, &side("[rapier]\nsubsteps = 2\npositions = \"trapezoid\""), "test").unwrap();
    assert_eq!(sim::rapier::default_substeps(&m), 2);
    assert_eq!(sim::rapier::default_positions(&m), sim::Positions::Trapezoid);
    let e = sim::compile::urdf_str(&urdf, &side("[rapier]\nsubsteps = 0"), "test").unwrap_err().to_string();
    assert!(e.contains("rapier.substeps"), "{e}");
    let e = sim::compile::urdf_str(&urdf, &side("[rapier]\npositions = \"rk4\""), "test").unwrap_err().to_string();
    assert!(e.contains("rapier.positions") && e.contains("rk4"), "{e}");
    let e = sim::compile::urdf_str(&urdf, &side("[rapier]\nsubstep = 2"), "test").unwrap_err().to_string();
    assert!(e.contains("substep"), "{e}");
    let m = sim::compile::urdf_str(&urdf, &side("[rapier]\nstepping = \"rk4\"\nsubsteps = 1"), "test").unwrap();
    assert_eq!(sim::rapier::default_stepping(&m), sim::Stepping::Rk4);
    assert_eq!(sim::rapier::default_substeps(&m), 16, "substeps, when asked for, take RK4's default");
    let e = sim::compile::urdf_str(&urdf, &side("[rapier]\nstepping = \"rk4\"\nsubsteps = 4"), "test")
        .unwrap_err()
        .to_string();
    assert!(e.contains("rapier.substeps") && e.contains("rk4"), "{e}");
    let e = sim::compile::urdf_str(&urdf, &side("[rapier]\nstepping = \"heun\""), "test").unwrap_err().to_string();
    assert!(e.contains("rapier.stepping") && e.contains("heun"), "{e}");
}
