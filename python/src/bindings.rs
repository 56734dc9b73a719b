//! `locomotion_gym._core`: one Rust env as a Python object. `locomotion_gym.Env` (Python) is the
//! `gymnasium.Env` over it; errors of the env come up as `ValueError` naming what was wrong.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use robots::{Env, Info};
use std::sync::{Mutex, MutexGuard};

/// One env of an id and keyword parameters. The env sits behind a lock so that a step can run
/// with the GIL released.
#[pyclass(name = "RustEnv", module = "locomotion_gym._core")]
struct RustEnv {
    env: Mutex<Box<dyn Env>>,
    /// The step's observation buffer (no allocation in the step itself).
    obs: Mutex<Vec<f64>>,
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
        let obs = Vec::with_capacity(env.obs_dim());
        Ok(RustEnv { env: Mutex::new(env), obs: Mutex::new(obs) })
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
        let action = action.as_slice().map_err(value_error)?.to_vec();
        let (out, obs) = py.detach(|| {
            let mut obs = self.obs.lock().unwrap_or_else(|p| p.into_inner());
            let out = self.lock().step_into(&action, &mut obs);
            (out, obs.clone())
        });
        let out = out.map_err(value_error)?;
        Ok((PyArray1::from_vec(py, obs), out.reward, out.terminated, out.truncated, info_dict(py, &out.info)?))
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

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RustEnv>()?;
    m.add("ENV_IDS", robots::ENV_IDS.to_vec())?;
    Ok(())
}
