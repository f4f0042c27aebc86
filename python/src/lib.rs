//! `gpugym._gpugym`: one gpugym batch as a Python object, the layer under the Gymnasium
//! vector env of `gpugym/__init__.py`.
//!
//! The arrays it hands out (`obs`, `rewards`, `terminated`, `truncated`, `final_obs`,
//! `final_meta`, `final_metric`, `pixels`) are numpy views of the batch's own output
//! buffers: no copy is made, and each view shows what the *latest* `reset` / `step` wrote.
//! They stay valid memory for as long as they exist (each holds a reference to the batch,
//! which frees its buffers only when the last reference is gone). Pixel stacks are gathered
//! from the frame rings into one `[N, 4, 64, 64]` buffer per step: the one copy.
//!
//! Every error of the crate (a bad param, a bad action, a GPU fault) is raised as
//! `ValueError` (bad input) or `RuntimeError` (the device) with the crate's own message,
//! which names the field; nothing panics across the boundary.

use gpugym::envs::ActionSpace;
use gpugym::render::{FRAME_PIXELS, STACK};
use gpugym::sim::{Backend, VecEnv};
use gpugym::{EnvConfig, Error};
use numpy::ndarray::{ArrayView, IxDyn};
use numpy::{PyArray, PyArray1, PyArrayDyn, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString};
use std::sync::Mutex;

/// The crate's errors as Python exceptions: input errors are `ValueError`, device and
/// file errors `RuntimeError`.
fn py_err(e: Error) -> PyErr {
    match e {
        Error::Gpu(_) | Error::Io { .. } => PyRuntimeError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// A Python value as the TOML value an env param takes.
fn toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        Ok(toml::Value::Boolean(v.extract()?))
    } else if v.is_instance_of::<PyInt>() {
        Ok(toml::Value::Integer(v.extract()?))
    } else if v.is_instance_of::<PyFloat>() {
        Ok(toml::Value::Float(v.extract()?))
    } else if v.is_instance_of::<PyString>() {
        Ok(toml::Value::String(v.extract()?))
    } else if let Ok(list) = v.cast::<PyList>() {
        let items: PyResult<Vec<_>> = list.iter().map(|x| toml_value(key, &x)).collect();
        Ok(toml::Value::Array(items?))
    } else {
        let ty = v.get_type().name()?;
        Err(PyValueError::new_err(format!(
            "params.{key}: a value of type {ty}; expected a bool, int, float, str or a list of them"
        )))
    }
}

/// A TOML param value as the Python value `toml_value` reads back.
fn py_value<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let items: PyResult<Vec<_>> = a.iter().map(|x| py_value(py, x)).collect();
            PyList::new(py, items?)?.into_any()
        }
        other => {
            return Err(PyValueError::new_err(format!(
                "params: a {} value, which no env param takes",
                other.type_str()
            )));
        }
    })
}

fn parse_backend(s: &str) -> PyResult<Backend> {
    match s {
        "auto" => Ok(Backend::Auto),
        "cpu" => Ok(Backend::Cpu),
        "gpu" => Ok(Backend::Gpu),
        _ => Err(PyValueError::new_err(format!("backend: `{s}`; expected \"auto\", \"cpu\" or \"gpu\""))),
    }
}

/// One batch of N instances of one env, on the CPU reference or the GPU backend.
#[pyclass(module = "gpugym._gpugym", name = "Batch")]
struct Batch {
    env: Mutex<Box<dyn VecEnv>>,
    /// `[N, 4, 64, 64]` stacks, gathered after every reset / step in pixel mode.
    pixels: Vec<u8>,
    /// What runs the batch (`cpu (2 threads)`, `gpu: <adapter>`), with why `auto` chose it.
    what: String,
    /// The resolved env config, as TOML.
    config: String,
}

impl Batch {
    fn with<T>(&self, f: impl FnOnce(&mut dyn VecEnv) -> T) -> T {
        let mut env = self.env.lock().unwrap_or_else(|p| p.into_inner());
        f(env.as_mut())
    }

    /// A numpy view of `len` elements at `ptr` with `shape`, kept alive by `owner`.
    ///
    /// SAFETY: `ptr` points into a buffer owned by the batch behind `owner` that is never
    /// reallocated or freed while the batch lives (the batch's output vectors are sized once).
    unsafe fn view<'py, T: numpy::Element>(
        owner: Bound<'py, Self>,
        ptr: *const T,
        len: usize,
        shape: &[usize],
    ) -> Bound<'py, PyArrayDyn<T>> {
        let slice = unsafe { std::slice::from_raw_parts(ptr, len) };
        let array = ArrayView::from_shape(IxDyn(shape), slice).expect("view shape matches the buffer");
        unsafe { PyArray::borrow_from_array(&array, owner.into_any()) }
    }

    fn gather(&mut self) -> PyResult<()> {
        let Self { env, pixels, .. } = self;
        let env = env.get_mut().unwrap_or_else(|p| p.into_inner());
        if env.obs_mode().pixels() { env.pixels_into(pixels).map_err(py_err) } else { Ok(()) }
    }
}

#[pymethods]
impl Batch {
    /// `Batch(env, num_envs, seed=0, backend="auto", obs=None, preset=None,
    /// action_repeat=None, params=None)`: `params` is a dict of the env's params (the
    /// `[params]` table of a TOML config).
    #[new]
    #[pyo3(signature = (env, num_envs, seed=0, backend="auto", obs=None, preset=None, action_repeat=None, params=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        env: &str,
        num_envs: i64,
        seed: i64,
        backend: &str,
        obs: Option<&str>,
        preset: Option<&str>,
        action_repeat: Option<i64>,
        params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let mut cfg = EnvConfig::new(env).map_err(py_err)?;
        let num_envs = usize::try_from(num_envs)
            .ok()
            .filter(|&n| n >= 1)
            .ok_or_else(|| PyValueError::new_err(format!("num_envs: {num_envs}; expected an integer >= 1")))?;
        let seed = u32::try_from(seed)
            .map_err(|_| PyValueError::new_err(format!("seed: {seed}; expected an integer in 0..=4294967295")))?;
        if let Some(o) = obs {
            cfg.set(&format!("obs=\"{o}\"")).map_err(py_err)?;
        }
        if let Some(p) = preset {
            cfg.preset = Some(p.to_string());
        }
        if let Some(r) = action_repeat {
            cfg.action_repeat = Some(
                u32::try_from(r)
                    .map_err(|_| PyValueError::new_err(format!("action_repeat: {r}; expected an integer 1 to 64")))?,
            );
        }
        if let Some(params) = params {
            for (k, v) in params.iter() {
                let key: String = k
                    .extract()
                    .map_err(|_| PyValueError::new_err("params: every key must be a str (an env param's name)"))?;
                let value = toml_value(&key, &v)?;
                cfg.params.insert(key, value);
            }
        }
        let backend = parse_backend(backend)?;
        let config = toml::to_string(&cfg)
            .map_err(|e| PyRuntimeError::new_err(format!("the resolved env config as TOML: {e}")))?;
        let (env, what) = py.detach(|| gpugym::sim::make(&cfg, num_envs, seed, backend, None)).map_err(py_err)?;
        let pixel_bytes = if env.obs_mode().pixels() { num_envs * STACK * FRAME_PIXELS } else { 0 };
        gpugym::memory::check_host_bytes("num_envs", "the gathered pixel stacks", pixel_bytes as u128)
            .map_err(py_err)?;
        let pixels = vec![0u8; pixel_bytes];
        let mut batch = Self { env: Mutex::new(env), pixels, what, config };
        batch.gather()?;
        Ok(batch)
    }

    /// Start every instance's first episode; with `seed`, key the episodes by it from now on.
    #[pyo3(signature = (seed=None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<i64>) -> PyResult<()> {
        let seed = seed
            .map(|s| u32::try_from(s).map_err(|_| PyValueError::new_err(format!("seed: {s}; expected 0..=4294967295"))))
            .transpose()?;
        let env = self.env.get_mut().unwrap_or_else(|p| p.into_inner());
        py.detach(|| {
            if let Some(s) = seed {
                env.reseed(s);
            }
            env.reset()
        })
        .map_err(py_err)?;
        self.gather()
    }

    /// `reset`, every instance started from the reset draws in `options` (a JSON object, e.g.
    /// LunarLander's `{"heights": [...], "initial_force": [fx, fy]}`).
    #[pyo3(signature = (options, seed=None))]
    fn reset_options(&mut self, py: Python<'_>, options: &str, seed: Option<i64>) -> PyResult<()> {
        let seed = seed
            .map(|s| u32::try_from(s).map_err(|_| PyValueError::new_err(format!("seed: {s}; expected 0..=4294967295"))))
            .transpose()?;
        let options: serde_json::Map<String, serde_json::Value> = serde_json::from_str(options)
            .map_err(|e| PyValueError::new_err(format!("options: {e}; expected a dict of reset draws")))?;
        let env = self.env.get_mut().unwrap_or_else(|p| p.into_inner());
        py.detach(|| {
            if let Some(s) = seed {
                env.reseed(s);
            }
            env.reset_with_options(&options)
        })
        .map_err(py_err)?;
        self.gather()
    }

    /// Step every instance with `actions`: float32, `[N * action_dim]` (discrete actions as
    /// integral floats). The GIL is released while the batch steps.
    fn step(&mut self, py: Python<'_>, actions: PyReadonlyArray1<'_, f32>) -> PyResult<()> {
        let actions = actions.as_slice().map_err(|_| PyValueError::new_err("actions: expected a contiguous array"))?;
        let Self { env, pixels, .. } = self;
        let env = env.get_mut().unwrap_or_else(|p| p.into_inner());
        py.detach(|| {
            env.step(actions)?;
            if env.obs_mode().pixels() { env.pixels_into(pixels) } else { Ok(()) }
        })
        .map_err(py_err)
    }

    /// `step`, but the instances with `hold[i] != 0` are left as they are (reward 0, not
    /// done, the same observation): Gymnasium's NEXT_STEP autoreset on this batch.
    fn step_holding(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray1<'_, f32>,
        hold: PyReadonlyArray1<'_, u8>,
    ) -> PyResult<()> {
        let actions = actions.as_slice().map_err(|_| PyValueError::new_err("actions: expected a contiguous array"))?;
        let hold = hold.as_slice().map_err(|_| PyValueError::new_err("hold: expected a contiguous array"))?;
        let Self { env, pixels, .. } = self;
        let env = env.get_mut().unwrap_or_else(|p| p.into_inner());
        py.detach(|| {
            env.step_holding(actions, hold)?;
            if env.obs_mode().pixels() { env.pixels_into(pixels) } else { Ok(()) }
        })
        .map_err(py_err)
    }

    /// `[N, obs_dim]` float32 state observations (a view; empty in pixel mode).
    fn obs<'py>(slf: Bound<'py, Self>) -> Bound<'py, PyArrayDyn<f32>> {
        let (ptr, n, od) = slf.borrow().with(|e| (e.obs().as_ptr(), e.num_envs(), e.obs().len() / e.num_envs()));
        unsafe { Self::view(slf, ptr, n * od, &[n, od]) }
    }

    /// `[N, obs_dim]` float32: the observation each instance ended its last episode with
    /// (a view; meaningful where that instance was done in the last step).
    fn final_obs<'py>(slf: Bound<'py, Self>) -> Bound<'py, PyArrayDyn<f32>> {
        let (ptr, n, len) = slf.borrow().with(|e| {
            let fo = &e.outputs().final_obs;
            (fo.as_ptr(), e.num_envs(), fo.len())
        });
        unsafe { Self::view(slf, ptr, len, &[n, len / n]) }
    }

    /// `[N, 4, 64, 64]` uint8 frame stacks, oldest frame first (a view of the gathered
    /// buffer; empty in state mode).
    fn pixels<'py>(slf: Bound<'py, Self>) -> Bound<'py, PyArrayDyn<u8>> {
        let (ptr, len) = {
            let b = slf.borrow();
            (b.pixels.as_ptr(), b.pixels.len())
        };
        let n = len / (STACK * FRAME_PIXELS);
        unsafe { Self::view(slf, ptr, len, &[n, STACK, 64, 64]) }
    }

    /// `[N]` float32 rewards (a view).
    fn rewards<'py>(slf: Bound<'py, Self>) -> Bound<'py, PyArrayDyn<f32>> {
        let (ptr, n) = slf.borrow().with(|e| (e.rewards().as_ptr(), e.num_envs()));
        unsafe { Self::view(slf, ptr, n, &[n]) }
    }

    /// `[N]` uint8 (0 / 1) terminated flags (a view).
    fn terminated<'py>(slf: Bound<'py, Self>) -> Bound<'py, PyArrayDyn<u8>> {
        let (ptr, n) = slf.borrow().with(|e| (e.terminated().as_ptr(), e.num_envs()));
        unsafe { Self::view(slf, ptr, n, &[n]) }
    }

    /// `[N]` uint8 (0 / 1) truncated flags (a view).
    fn truncated<'py>(slf: Bound<'py, Self>) -> Bound<'py, PyArrayDyn<u8>> {
        let (ptr, n) = slf.borrow().with(|e| (e.truncated().as_ptr(), e.num_envs()));
        unsafe { Self::view(slf, ptr, n, &[n]) }
    }

    /// The episodes that ended in the last step, or None: `(indices, done, returns, lengths,
    /// metrics)`, new arrays: the instances' indices ascending (int64), and `[N]` arrays
    /// (done as uint8, return float32, length int64, the env metric float32) that are 0
    /// where an instance went on. One branch-free pass, with the GIL released.
    #[allow(clippy::type_complexity)]
    fn finished<'py>(
        &self,
        py: Python<'py>,
    ) -> Option<(
        Bound<'py, PyArray1<i64>>,
        Bound<'py, PyArray1<u8>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<i64>>,
        Bound<'py, PyArray1<f32>>,
    )> {
        let env = self.env.lock().unwrap_or_else(|p| p.into_inner());
        let out = env.outputs();
        let n = out.rewards.len();
        let (t, u) = (&out.terminated, &out.truncated);
        let done: Vec<u8> = t.iter().zip(u).map(|(a, b)| ((a | b) != 0) as u8).collect();
        let count: usize = done.iter().map(|&d| d as usize).sum();
        if count == 0 {
            return None;
        }
        let mut idx = vec![0i64; n + 1];
        let mut k = 0;
        for (i, &d) in done.iter().enumerate() {
            idx[k] = i as i64;
            k += d as usize;
        }
        idx.truncate(count);
        let mask = |d: u8| if d != 0 { 1.0f32 } else { 0.0 };
        let ret: Vec<f32> = out.final_meta.iter().zip(&done).map(|(m, &d)| m.ep_return * mask(d)).collect();
        let len: Vec<i64> = out.final_meta.iter().zip(&done).map(|(m, &d)| m.t as i64 * d as i64).collect();
        let metric: Vec<f32> = out.final_metric.iter().zip(&done).map(|(&x, &d)| x * mask(d)).collect();
        drop(env);
        Some((
            PyArray1::from_vec(py, idx),
            PyArray1::from_vec(py, done),
            PyArray1::from_vec(py, ret),
            PyArray1::from_vec(py, len),
            PyArray1::from_vec(py, metric),
        ))
    }

    /// `[N, 4]` uint32: the bookkeeping each instance ended its last episode with, as
    /// `(episode, length, return as float32 bits, frame-ring position)` (a view).
    fn final_meta<'py>(slf: Bound<'py, Self>) -> Bound<'py, PyArrayDyn<u32>> {
        let (ptr, n) = slf.borrow().with(|e| (e.outputs().final_meta.as_ptr() as *const u32, e.num_envs()));
        unsafe { Self::view(slf, ptr, 4 * n, &[n, 4]) }
    }

    /// `[N]` float32: the env metric (moon hits, landings) each instance ended its last
    /// episode with (a view; 0 for envs without one).
    fn final_metric<'py>(slf: Bound<'py, Self>) -> Bound<'py, PyArrayDyn<f32>> {
        let (ptr, n) = slf.borrow().with(|e| (e.outputs().final_metric.as_ptr(), e.num_envs()));
        unsafe { Self::view(slf, ptr, n, &[n]) }
    }

    /// The final `[4, 64, 64]` stacks of the instances `indices` (a new array
    /// `[len(indices), 4, 64, 64]`; pixel mode only).
    fn final_pixels<'py>(&self, py: Python<'py>, indices: Vec<usize>) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
        let stack = STACK * FRAME_PIXELS;
        let mut out = vec![0u8; indices.len() * stack];
        self.with(|e| {
            for (k, &i) in indices.iter().enumerate() {
                e.final_pixels_into(i, &mut out[k * stack..(k + 1) * stack])?;
            }
            Ok(())
        })
        .map_err(py_err)?;
        let array = numpy::ndarray::Array::from_shape_vec(IxDyn(&[indices.len(), STACK, 64, 64]), out)
            .expect("shape matches the buffer");
        Ok(PyArray::from_owned_array(py, array))
    }

    /// `[N, 64, 64]` uint8: every instance's current state drawn as the agent sees it (a new
    /// array, either obs mode).
    fn frames<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
        let n = self.with(|e| e.num_envs());
        gpugym::memory::check_host_bytes("num_envs", "the rendered frames", (n * FRAME_PIXELS) as u128)
            .map_err(py_err)?;
        let mut out = vec![0u8; n * FRAME_PIXELS];
        self.with(|e| e.frames_into(&mut out)).map_err(py_err)?;
        let array = numpy::ndarray::Array::from_shape_vec(IxDyn(&[n, 64, 64]), out).expect("shape matches");
        Ok(PyArray::from_owned_array(py, array))
    }

    /// The same loop as `gpugym bench` (host actions from a few pre-drawn random sets),
    /// timed in Rust: seconds for `steps` steps after `warmup`. With `gather`, pixel stacks
    /// are gathered after every step as the Python env does.
    #[pyo3(signature = (steps, warmup=10, seed=0, gather=true))]
    fn bench_rust(&mut self, py: Python<'_>, steps: usize, warmup: usize, seed: u64, gather: bool) -> PyResult<f64> {
        let Self { env, pixels, .. } = self;
        let env = env.get_mut().unwrap_or_else(|p| p.into_inner());
        py.detach(|| -> gpugym::Result<f64> {
            let sets = gpugym::bench::random_action_sets(env.as_ref(), seed);
            let pixel = gather && env.obs_mode().pixels();
            let mut go = |k: usize, env: &mut Box<dyn VecEnv>| -> gpugym::Result<()> {
                for i in 0..k {
                    env.step(&sets[i % sets.len()])?;
                    if pixel {
                        env.pixels_into(pixels)?;
                    }
                }
                Ok(())
            };
            go(warmup, env)?;
            let t = std::time::Instant::now();
            go(steps, env)?;
            Ok(t.elapsed().as_secs_f64())
        })
        .map_err(py_err)
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.with(|e| e.num_envs())
    }
    #[getter]
    fn env_name(&self) -> String {
        self.with(|e| e.env_name().to_string())
    }
    /// "state", "pixels" or "pixels+state".
    #[getter]
    fn obs_mode(&self) -> &'static str {
        self.with(|e| e.obs_mode()).name()
    }
    /// The names of the scalars "pixels+state" gives beside the frames (`obs` holds them,
    /// `[N, len(scalar_names)]`); empty in the other modes.
    #[getter]
    fn scalar_names(&self) -> Vec<&'static str> {
        self.with(|e| e.spec().scalar_names.clone())
    }
    /// (low, high) of those scalars, lists of `len(scalar_names)` floats.
    #[getter]
    fn scalar_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        self.with(|e| e.spec().scalar_bounds.clone())
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.with(|e| e.obs_dim())
    }
    /// (low, high) of the state observation, lists of obs_dim floats.
    #[getter]
    fn obs_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        self.with(|e| e.obs_bounds())
    }
    /// `("discrete", n)` or `("box", low, high)`.
    #[getter]
    fn action_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let space = self.with(|e| e.action_space().clone());
        Ok(match space {
            ActionSpace::Discrete(k) => ("discrete", k).into_pyobject(py)?.into_any(),
            ActionSpace::Box { low, high } => ("box", low, high).into_pyobject(py)?.into_any(),
        })
    }
    /// Physics steps after which an episode is truncated.
    #[getter]
    fn max_episode_steps(&self) -> u32 {
        self.with(|e| e.max_episode_steps())
    }
    #[getter]
    fn action_repeat(&self) -> u32 {
        self.with(|e| e.spec().batch.action_repeat)
    }
    /// The env's per-episode metric ("hits", "landings"), or None.
    #[getter]
    fn metric_name(&self) -> Option<&'static str> {
        self.with(|e| e.metric_name())
    }
    /// What runs the batch: `cpu (2 threads)` or `gpu: <adapter>`, with why `auto` chose it.
    #[getter]
    fn describe(&self) -> String {
        self.what.clone()
    }
    /// The resolved env config (env, obs, preset, action_repeat, params) as TOML text.
    #[getter]
    fn config(&self) -> String {
        self.config.clone()
    }
}

/// Every registered env: (name, default obs mode, one-line summary).
#[pyfunction]
fn envs() -> Vec<(&'static str, &'static str, &'static str)> {
    gpugym::envs::REGISTRY.iter().map(|i| (i.name, i.default_obs.name(), i.summary)).collect()
}

/// Every registered env with what the package and its tests need: (name, Gymnasium id,
/// default obs mode, summary, the test variants as lists of `key=value` overrides, whether
/// it has a GPU port).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn registry() -> Vec<(&'static str, &'static str, &'static str, &'static str, Vec<Vec<&'static str>>, bool)> {
    gpugym::envs::REGISTRY
        .iter()
        .map(|i| {
            let obs = i.default_obs.name();
            (i.name, i.gym_id, obs, i.summary, i.test_variants.iter().map(|v| v.to_vec()).collect(), i.gpu)
        })
        .collect()
}

/// More Gymnasium ids: (env name, id, param, value), the id making the env with that param.
#[pyfunction]
fn gym_aliases() -> Vec<(&'static str, &'static str, &'static str, &'static str)> {
    gpugym::envs::REGISTRY
        .iter()
        .flat_map(|i| i.gym_aliases.iter().map(move |&(id, key, value)| (i.name, id, key, value)))
        .collect()
}

/// A trained run's policy, loaded from its checkpoint by the learner that wrote it (so it
/// acts exactly as `gpugym eval` acts): observations in, env actions out.
#[pyclass(module = "gpugym._gpugym", name = "Policy", unsendable)]
struct Policy {
    inner: gpugym::learn::LoadedPolicy,
    config: String,
}

#[pymethods]
impl Policy {
    /// `[n, obs_len]` float32 observations (state floats, or `[4, 64, 64]` stacks as 0..255
    /// floats, flattened) to `[n, action_dim]` float32 env actions (a discrete action is its
    /// index as a float).
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: numpy::PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray<f32, numpy::Ix2>>> {
        let view = obs.as_array();
        let n = view.nrows();
        let flat: Vec<f32> = match view.as_slice() {
            Some(s) => s.to_vec(),
            None => view.iter().copied().collect(),
        };
        let actions = self.inner.act(&flat, n).map_err(py_err)?;
        let arr = numpy::ndarray::Array2::from_shape_vec((n, self.inner.spec.space.dim()), actions)
            .map_err(|e| PyRuntimeError::new_err(format!("the policy's actions: {e}")))?;
        Ok(PyArray::from_owned_array(py, arr))
    }
    /// The env the policy was trained on (`lunar_lander`).
    #[getter]
    fn env(&self) -> String {
        self.inner.config.env.env.clone()
    }
    /// `state`, `pixels` or `pixels+state`.
    #[getter]
    fn obs(&self) -> &'static str {
        self.inner.spec.batch.obs.name()
    }
    /// Floats per observation.
    #[getter]
    fn obs_len(&self) -> usize {
        self.inner.obs_len
    }
    /// The config table that trained it (`ppo`, `sac`, `neat`).
    #[getter]
    fn algorithm(&self) -> &'static str {
        self.inner.config.algo.name()
    }
    /// The run's resolved config, as TOML.
    #[getter]
    fn config(&self) -> String {
        self.config.clone()
    }
    /// What to make the env `gpugym eval` plays the policy on with (`make_vec`'s keywords:
    /// `obs`, `preset`, `action_repeat` and the env's params, after the run's `eval_set`).
    fn env_kwargs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let env = self.inner.eval_env().map_err(py_err)?;
        let out = PyDict::new(py);
        out.set_item("obs", env.obs_mode().name())?;
        if let Some(p) = &env.preset {
            out.set_item("preset", p)?;
        }
        if let Some(r) = env.action_repeat {
            out.set_item("action_repeat", r)?;
        }
        for (k, v) in &env.params {
            out.set_item(k, py_value(py, v)?)?;
        }
        Ok(out)
    }
    /// The seed of `gpugym eval`'s batch (its episodes).
    #[getter]
    fn eval_seed(&self) -> u32 {
        self.inner.eval_seed()
    }
    /// Actions of a discrete space (`n`), or 0 for a continuous one.
    #[getter]
    fn discrete(&self) -> u32 {
        match self.inner.spec.space {
            ActionSpace::Discrete(n) => n,
            ActionSpace::Box { .. } => 0,
        }
    }
    /// A continuous space's bounds (empty lists for a discrete one).
    #[getter]
    fn bounds(&self) -> (Vec<f32>, Vec<f32>) {
        match &self.inner.spec.space {
            ActionSpace::Discrete(_) => (Vec::new(), Vec::new()),
            ActionSpace::Box { low, high } => (low.clone(), high.clone()),
        }
    }
}

/// The policy of the run directory `run` (what `gpugym train` wrote), from its checkpoint;
/// `sample` draws its actions, seeded by `seed` (default: as `gpugym eval --sample` seeds).
#[pyfunction]
#[pyo3(signature = (run, sample = false, seed = None))]
fn load_policy(run: std::path::PathBuf, sample: bool, seed: Option<u64>) -> PyResult<Policy> {
    let inner = gpugym::learn::LoadedPolicy::open(&run, sample, seed).map_err(py_err)?;
    let config = inner.config.to_toml().map_err(py_err)?;
    Ok(Policy { inner, config })
}

#[pymodule]
fn _gpugym(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Batch>()?;
    m.add_class::<Policy>()?;
    m.add_function(wrap_pyfunction!(load_policy, m)?)?;
    m.add_function(wrap_pyfunction!(envs, m)?)?;
    m.add_function(wrap_pyfunction!(registry, m)?)?;
    m.add_function(wrap_pyfunction!(gym_aliases, m)?)?;
    m.add("FRAME_SIDE", 64)?;
    m.add("STACK", STACK)?;
    Ok(())
}
