//! `locomotion_gym._core`: one Rust env as a Python object. `locomotion_gym.Env` (Python) is the
//! `gymnasium.Env` over it; errors of the env come up as `ValueError` naming what was wrong.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use robots::{Autoreset, Env, Info, VecEnv};
use std::sync::{Mutex, MutexGuard};

/// One env of an id and keyword parameters. The env sits behind a lock so that a step can run
/// with the GIL released.
#[pyclass(name = "RustEnv", module = "locomotion_gym._core")]
struct RustEnv {
    env: Mutex<Box<dyn Env>>,
}

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn info_dict<'py>(py: Python<'py>, info: &Info) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in info.values.iter() {
        d.set_item(k, v)?;
    }
    if info.unstable {
        // The simulation blew up and the episode was terminated (robots' instability guard).
        d.set_item("unstable", true)?;
    }
    Ok(d)
}

impl RustEnv {
    fn lock(&self) -> MutexGuard<'_, Box<dyn Env>> {
        // A panic inside a step poisons the lock; the env's state is then unknown, but reading
        // it is memory-safe, and the panic already came up as an exception.
        self.env.lock().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl RustEnv {
    /// The env `env_id` with the keyword parameters of the JSON object `kwargs_json`.
    #[new]
    fn new(env_id: &str, kwargs_json: &str) -> PyResult<Self> {
        let env = crate::make(env_id, kwargs_json).map_err(value_error)?;
        Ok(RustEnv { env: Mutex::new(env) })
    }

    /// Start an episode (`seed` reseeds the reset noise): the observation and the info.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyDict>)> {
        let (obs, info) = py.detach(|| self.lock().reset(seed));
        Ok((PyArray1::from_vec(py, obs), info_dict(py, &info)?))
    }

    /// One env step with the GIL released: (observation, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, bool, bool, Bound<'py, PyDict>)> {
        let action = action.as_slice().map_err(value_error)?;
        // The observation becomes the numpy array's buffer, so the step's own Vec is the one to hand over.
        let s = py.detach(|| self.lock().step(action)).map_err(value_error)?;
        Ok((PyArray1::from_vec(py, s.obs), s.reward, s.terminated, s.truncated, info_dict(py, &s.info)?))
    }

    /// Set (qpos, qvel) as Gymnasium's `MujocoEnv.set_state` does.
    fn set_state(&self, qpos: PyReadonlyArray1<'_, f64>, qvel: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        let (q, v) = (qpos.as_slice().map_err(value_error)?, qvel.as_slice().map_err(value_error)?);
        self.lock().set_state(q, v).map_err(value_error)
    }

    /// The observation of the current state.
    fn obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.lock().obs())
    }

    #[getter]
    fn env_id(&self) -> String {
        self.lock().id().to_string()
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.lock().obs_dim()
    }
    #[getter]
    fn action_low(&self) -> Vec<f64> {
        self.lock().action_space().low
    }
    #[getter]
    fn action_high(&self) -> Vec<f64> {
        self.lock().action_space().high
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.lock().dt()
    }
    #[getter]
    fn frame_skip(&self) -> usize {
        crate::frame_skip(self.lock().as_ref())
    }
    #[getter]
    fn max_episode_steps(&self) -> usize {
        self.lock().max_episode_steps()
    }
    #[getter]
    fn elapsed_steps(&self) -> usize {
        self.lock().elapsed_steps()
    }
    #[getter]
    fn qpos<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.lock().data().qpos)
    }
    #[getter]
    fn qvel<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.lock().data().qvel)
    }
    /// Gymnasium's `init_qpos`: the model's reference configuration.
    #[getter]
    fn init_qpos<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.lock().model().qpos0)
    }
    /// Gymnasium's `init_qvel`: zero.
    #[getter]
    fn init_qvel<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, vec![0.0; self.lock().model().nv])
    }
    #[getter]
    fn body_names(&self) -> Vec<String> {
        self.lock().model().bodies.iter().map(|b| b.name.clone()).collect()
    }
    /// The observation's parts as (name, start, length).
    #[getter]
    fn observation_structure(&self) -> Vec<(String, usize, usize)> {
        crate::observation_structure(self.lock().as_ref()).into_iter().map(|(n, s, l)| (n.to_string(), s, l)).collect()
    }

    /// Gymnasium's `get_body_com(name)`.
    fn get_body_com<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = crate::body_com(self.lock().as_ref(), name).map_err(value_error)?;
        Ok(PyArray1::from_slice(py, &p))
    }

    /// An RGB frame of the current state, `height` x `height` x 3 bytes (the project's software
    /// renderer), with the GIL released.
    fn render<'py>(&self, py: Python<'py>, width: usize, height: usize) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        if width == 0 || height == 0 {
            return Err(value_error(format!("render size {width}x{height}: both must be positive")));
        }
        let rgb = py.detach(|| robots::render::rgb_array(self.lock().as_ref(), width, height));
        PyArray1::from_vec(py, rgb).reshape([height, width, 3])
    }
}

/// The infos of a batch as Gymnasium's vector envs give them: per key, an array over the
/// instances (0 where an instance has none) and under `_key` the mask of those that have it.
fn batch_infos<'py>(py: Python<'py>, infos: &[Info], only: Option<&[bool]>) -> PyResult<Bound<'py, PyDict>> {
    let k = infos.len();
    let mut keys: Vec<&'static str> = Vec::new();
    for (i, info) in infos.iter().enumerate() {
        if only.is_none_or(|m| m[i]) {
            for (key, _) in info.values.iter() {
                if !keys.contains(&key) {
                    keys.push(key);
                }
            }
        }
    }
    let d = PyDict::new(py);
    for key in keys {
        let (mut values, mut mask) = (vec![0.0; k], vec![false; k]);
        for (i, info) in infos.iter().enumerate() {
            if only.is_none_or(|m| m[i]) {
                if let Some(v) = info.values.get(key) {
                    (values[i], mask[i]) = (v, true);
                }
            }
        }
        d.set_item(key, PyArray1::from_vec(py, values))?;
        d.set_item(format!("_{key}"), PyArray1::from_vec(py, mask))?;
    }
    Ok(d)
}

/// K instances of one env stepped on Rust threads with the GIL released (robots' `VecEnv`).
#[pyclass(name = "RustVecEnv", module = "locomotion_gym._core")]
struct RustVecEnv {
    venv: Mutex<VecEnv>,
    mode: Autoreset,
}

/// A batch step's arrays: observations, rewards, terminated, truncated, infos, and in same-step
/// mode the final observations and the mask of the instances whose episode ended.
type BatchStep<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyDict>,
    Option<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<bool>>)>,
);

impl RustVecEnv {
    fn lock(&self) -> MutexGuard<'_, VecEnv> {
        self.venv.lock().unwrap_or_else(|p| p.into_inner())
    }
}

fn rows<'py>(py: Python<'py>, flat: &[f64], k: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    PyArray1::from_slice(py, flat).reshape([k, flat.len() / k.max(1)])
}

#[pymethods]
impl RustVecEnv {
    /// `num_envs` instances of `env_id` with the keyword parameters of `kwargs_json`, stepped on
    /// `threads` threads (None: rayon's default), autoreset "next_step" or "same_step".
    #[new]
    #[pyo3(signature = (env_id, kwargs_json, num_envs, threads=None, autoreset="next_step"))]
    fn new(
        env_id: &str,
        kwargs_json: &str,
        num_envs: usize,
        threads: Option<usize>,
        autoreset: &str,
    ) -> PyResult<Self> {
        let mode = match autoreset {
            "next_step" => Autoreset::NextStep,
            "same_step" => Autoreset::SameStep,
            other => return Err(value_error(format!("autoreset mode {other:?}: not next_step or same_step"))),
        };
        if num_envs == 0 {
            return Err(value_error("num_envs must be positive"));
        }
        let kwargs = match serde_json::from_str(kwargs_json) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => return Err(value_error(format!("{env_id}: keyword parameters must be a JSON mapping"))),
        };
        let mut b = VecEnv::builder(env_id).kwargs(kwargs).num_envs(num_envs).autoreset(mode);
        if let Some(t) = threads {
            b = b.threads(t);
        }
        let venv = b.build().map_err(value_error)?;
        Ok(RustVecEnv { venv: Mutex::new(venv), mode })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.lock().num_envs()
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.lock().obs_dim()
    }
    #[getter]
    fn action_low(&self) -> Vec<f64> {
        self.lock().action_space().low.clone()
    }
    #[getter]
    fn action_high(&self) -> Vec<f64> {
        self.lock().action_space().high.clone()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.lock().dt()
    }

    /// Reset every instance, or those `mask` selects; instance i with seed `seed + i`.
    #[pyo3(signature = (seed=None, mask=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyDict>)> {
        let mut guard = self.lock();
        let venv: &mut VecEnv = &mut guard;
        py.detach(|| match &mask {
            Some(m) => venv.reset_masked(seed, m).map(|_| ()),
            None => {
                venv.reset(seed);
                Ok(())
            }
        })
        .map_err(value_error)?;
        let k = venv.num_envs();
        Ok((rows(py, venv.obs(), k)?, batch_infos(py, venv.infos(), mask.as_deref())?))
    }

    /// One step of every instance (`actions`: num_envs x action_dim), the GIL released.
    fn step<'py>(&self, py: Python<'py>, actions: PyReadonlyArray2<'py, f64>) -> PyResult<BatchStep<'py>> {
        let mut guard = self.lock();
        let venv: &mut VecEnv = &mut guard;
        let (k, ad) = (venv.num_envs(), venv.action_dim());
        if actions.shape() != [k, ad] {
            return Err(value_error(format!("actions of shape {:?}, the batch is ({k}, {ad})", actions.shape())));
        }
        let flat = actions.as_slice().map_err(value_error)?;
        py.detach(|| venv.step(flat)).map_err(value_error)?;
        let done: Vec<bool> = (0..k).map(|i| venv.done(i)).collect();
        let finals = match self.mode {
            Autoreset::SameStep => Some((rows(py, venv.final_obs(), k)?, PyArray1::from_vec(py, done))),
            Autoreset::NextStep => None,
        };
        Ok((
            rows(py, venv.obs(), k)?,
            PyArray1::from_slice(py, venv.rewards()),
            PyArray1::from_slice(py, venv.terminated()),
            PyArray1::from_slice(py, venv.truncated()),
            batch_infos(py, venv.infos(), None)?,
            finals,
        ))
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RustEnv>()?;
    m.add_class::<RustVecEnv>()?;
    m.add("ENV_IDS", robots::ENV_IDS.to_vec())?;
    Ok(())
}
