//! Model facts equal MuJoCo's compiled model (tests/data/<env>.model.json, dumped by
//! tools/dump_model.py): masses and principal inertias to 1e-5 relative, joint ranges, damping,
//! armature, stiffness, gears and ctrlranges exactly, and the invweights MuJoCo derives at qpos0.

mod common;
use serde_json::Value;

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap()
}
fn nums(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(num).collect()
}
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

#[test]
fn model_facts_equal_mujocos_compiled_model() {
    let dir = format!("{}/tests/data", env!("CARGO_MANIFEST_DIR"));
    let mut checked = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if !name.ends_with(".model.json") {
            continue;
        }
        let j: Value = serde_json::from_str(&std::fs::read_to_string(common::data(&name)).unwrap()).unwrap();
        let id = j["env"].as_str().unwrap();
        let env = robots::make_default(id).unwrap();
        let m = env.model();
        assert_eq!(m.nq as u64, j["nq"].as_u64().unwrap(), "{id} nq");
        assert_eq!(m.nv as u64, j["nv"].as_u64().unwrap(), "{id} nv");
        assert_eq!(m.opt.timestep, num(&j["timestep"]), "{id} timestep");
        assert_eq!((env.dt() / m.opt.timestep).round() as u64, j["frame_skip"].as_u64().unwrap(), "{id} frame_skip");
        let bodies = j["bodies"].as_array().unwrap();
        assert_eq!(m.bodies.len(), bodies.len(), "{id} body count");
        for (i, (b, jb)) in m.bodies.iter().zip(bodies).enumerate() {
            // MuJoCo bodies without a name are called body<id> in our URDFs.
            let want = jb["name"].as_str().map(str::to_string).unwrap_or(format!("body{i}"));
            assert_eq!(b.name, want, "{id} body order");
            let mass = num(&jb["mass"]);
            assert!(
                rel(b.mass, mass) <= 1e-5 || (mass == 0.0 && b.mass == 0.0),
                "{id} {} mass {} vs {mass}",
                b.name,
                b.mass
            );
            for (k, want) in nums(&jb["inertia"]).into_iter().enumerate() {
                let got = b.principal_inertia[k];
                assert!(
                    rel(got, want) <= 1e-5 || (want == 0.0 && got == 0.0),
                    "{id} {} inertia[{k}] {got} vs {want}",
                    b.name
                );
            }
            let iw = nums(&jb["invweight0"]);
            for k in 0..2 {
                assert!(
                    (b.invweight0[k] - iw[k]).abs() <= 1e-9 * (1.0 + iw[k].abs()),
                    "{id} {} invweight0[{k}] {} vs {}",
                    b.name,
                    b.invweight0[k],
                    iw[k]
                );
            }
        }
        let joints = j["joints"].as_array().unwrap();
        assert_eq!(m.joints.len(), joints.len());
        for (jt, jj) in m.joints.iter().zip(joints) {
            assert_eq!(jt.name, jj["name"].as_str().unwrap(), "{id} joint order");
            assert_eq!(jt.limited, jj["limited"].as_bool().unwrap(), "{id} {} limited", jt.name);
            if jt.limited {
                assert_eq!(jt.range.to_vec(), nums(&jj["range"]), "{id} {} range", jt.name);
            }
            assert_eq!(m.dof_damping[jt.dof_adr], num(&jj["damping"]), "{id} {} damping", jt.name);
            assert_eq!(m.dof_armature[jt.dof_adr], num(&jj["armature"]), "{id} {} armature", jt.name);
            assert_eq!(jt.stiffness, num(&jj["stiffness"]), "{id} {} stiffness", jt.name);
            let iw = num(&jj["invweight0"]);
            assert!((m.dof_invweight0[jt.dof_adr] - iw).abs() <= 1e-9 * (1.0 + iw), "{id} {} dof_invweight0", jt.name);
        }
        let acts = j["actuators"].as_array().unwrap();
        assert_eq!(m.actuators.len(), acts.len());
        for (a, ja) in m.actuators.iter().zip(acts) {
            assert_eq!(m.joints[a.joint].name, ja["joint"].as_str().unwrap());
            assert_eq!(a.gear, num(&ja["gear"]), "{id} gear");
            assert_eq!(a.ctrlrange.to_vec(), nums(&ja["ctrlrange"]), "{id} ctrlrange");
        }
        assert_eq!(m.qpos0, nums(&j["qpos0"]), "{id} qpos0");
        checked += 1;
    }
    assert!(checked >= 2, "no model dumps found");
}
