//! The Rust side of the Python package `locomotion_gym` (issue 47): what its `Env` asks of an
//! env, apart from Python. With the `python` feature (maturin's build), [`bindings`] wraps it as
//! the extension module `locomotion_gym._core`; without it the crate is this file alone, so
//! `cargo test --workspace` tests it and never links libpython.

use robots::Env;
use serde_json::{Map, Value};

#[cfg(feature = "python")]
mod bindings;

/// The env `id` with the keyword parameters of the JSON object `kwargs_json` (Python's
/// `json.dumps(kwargs)`); the error names the id, the parameter or what the text is.
pub fn make(id: &str, kwargs_json: &str) -> Result<Box<dyn Env>, String> {
    let kwargs: Map<String, Value> = match serde_json::from_str(kwargs_json) {
        Ok(Value::Object(m)) => m,
        Ok(other) => return Err(format!("{id}: keyword parameters must be a mapping, not {other}")),
        Err(e) => return Err(format!("{id}: keyword parameters are not JSON: {e}")),
    };
    robots::make(id, &kwargs).map_err(|e| e.to_string())
}

/// Gymnasium's `frame_skip`: physics steps per env step.
pub fn frame_skip(env: &dyn Env) -> usize {
    (env.dt() / env.model().opt.timestep).round() as usize
}

/// Gymnasium's `get_body_com(name)`: the body's frame origin in the world (MuJoCo's `xpos`; a
/// body is a link of the model with the links fused into it).
pub fn body_com(env: &dyn Env, name: &str) -> Result<[f64; 3], String> {
    let model = env.model();
    let id = model.body_id(name).ok_or_else(|| {
        let names: Vec<&str> = model.bodies.iter().map(|b| b.name.as_str()).collect();
        format!("{}: no body '{name}' (bodies: {})", env.id(), names.join(", "))
    })?;
    let p = env.data().xpos[model.bodies[id].link];
    Ok([p.x, p.y, p.z])
}

/// The observation's parts as (name, start, length), in order (Gymnasium v5's
/// `observation_structure`).
pub fn observation_structure(env: &dyn Env) -> Vec<(&'static str, usize, usize)> {
    let mut start = 0;
    env.obs_blocks()
        .into_iter()
        .map(|b| {
            let part = (b.name, start, b.len);
            start += b.len;
            part
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_ids_and_parameters_are_named() {
        let err = |id: &str, kwargs: &str| make(id, kwargs).err().expect("an error");
        let e = err("Hoper-v4", "{}");
        assert!(e.contains("Hoper-v4"), "{e}");
        let e = err("Hopper-v4", r#"{"ctrl_cost_weigth": 1.0}"#);
        assert!(e.contains("ctrl_cost_weigth"), "{e}");
        let e = err("Hopper-v4", "[1]");
        assert!(e.contains("mapping"), "{e}");
        let e = err("Hopper-v4", "{");
        assert!(e.contains("not JSON"), "{e}");
    }

    #[test]
    fn frame_skip_body_com_and_structure() {
        let mut env = make("Hopper-v4", r#"{"physics": "mujoco"}"#).unwrap();
        env.reset(Some(3));
        assert_eq!(frame_skip(env.as_ref()), 4, "Hopper's frame_skip is 4");
        let torso = body_com(env.as_ref(), "torso").unwrap();
        assert!((torso[2] - 1.25).abs() < 0.01, "torso height after reset: {torso:?}");
        assert!(body_com(env.as_ref(), "head").unwrap_err().contains("torso"));
        let parts = observation_structure(env.as_ref());
        let total: usize = parts.iter().map(|p| p.2).sum();
        assert_eq!(total, env.obs_dim());
        let ant = make("Ant-v5", "{}").unwrap();
        let names: Vec<&str> = observation_structure(ant.as_ref()).iter().map(|p| p.0).collect();
        assert!(names.len() > 1, "Ant's observation has parts: {names:?}");
    }
}
