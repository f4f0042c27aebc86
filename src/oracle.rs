//! The transition oracle behind `gpugym step`: one JSON line in, one JSON line out, so that
//! any outside implementation (Gymnasium's CartPole, a Python port) can be held against
//! this one.
//!
//! Input: `{"state": {field: value, ...}, "action": a}` with optional `"t"` (steps already
//! taken in the episode, for truncation), `"seed"`, `"env_index"`, `"episode"` (the RNG key).
//! State fields are named as in the env's state struct; fields left out take their reset
//! values (the reset of that key, or with `"options"` the reset that takes those draws, as
//! Python's `reset(options=...)` does: `lunar_lander`'s `heights` and `initial_force`). Output: `{"state", "obs", "reward", "terminated",
//! "truncated"}`, where `state` is the state the step reached, before any auto-reset.

use crate::envs::Env;
use crate::error::{Error, Result};
use crate::rng::{Rng, episode_key};
use serde_json::{Map, Value, json};

const KEYS: [&str; 7] = ["state", "action", "t", "seed", "env_index", "episode", "options"];

/// One parsed oracle request.
pub struct Request<S> {
    pub state: S,
    pub action: Vec<f32>,
    pub t: u32,
    pub seed: u32,
    pub env_index: u32,
    pub episode: u32,
}

fn u32_field(obj: &Map<String, Value>, key: &str) -> Result<u32> {
    match obj.get(key) {
        None => Ok(0),
        Some(v) => v
            .as_u64()
            .and_then(|x| u32::try_from(x).ok())
            .ok_or_else(|| Error::invalid(key, format!("{v}; expected an integer in 0..=4294967295"))),
    }
}

/// Parse one line for env `E`.
pub fn parse<E: Env>(line: &str, p: &E::Params) -> Result<Request<E::State>> {
    let v: Value = serde_json::from_str(line).map_err(|e| Error::Config(format!("not a JSON object: {e}")))?;
    let obj = v
        .as_object()
        .ok_or_else(|| Error::Config("expected a JSON object {\"state\": {...}, \"action\": ...}".into()))?;
    if let Some(k) = obj.keys().find(|k| !KEYS.contains(&k.as_str())) {
        return Err(Error::UnknownKey { key: k.clone(), expected: KEYS.join(", ") });
    }
    let (seed, env_index, episode, t) =
        (u32_field(obj, "seed")?, u32_field(obj, "env_index")?, u32_field(obj, "episode")?, u32_field(obj, "t")?);
    let mut rng = Rng::new(episode_key(seed, env_index, episode), 0);
    let reset = match obj.get("options") {
        None => E::reset(&mut rng, p),
        Some(Value::Object(options)) => E::reset_from_options(options, &mut rng, p)?,
        Some(other) => return Err(Error::invalid("options", format!("{other}; expected an object of reset draws"))),
    };
    let base = match serde_json::to_value(reset) {
        Ok(Value::Object(m)) => m,
        _ => unreachable!("env states serialize to JSON objects"),
    };
    let mut merged = base.clone();
    match obj.get("state") {
        None => {}
        Some(Value::Object(given)) => {
            for (k, val) in given {
                if !base.contains_key(k) {
                    return Err(Error::UnknownStateField {
                        env: E::NAME.into(),
                        field: k.clone(),
                        expected: base.keys().cloned().collect::<Vec<_>>().join(", "),
                    });
                }
                // Check fields one at a time so that a type error names its field.
                let mut probe = base.clone();
                probe.insert(k.clone(), val.clone());
                serde_json::from_value::<E::State>(Value::Object(probe))
                    .map_err(|e| Error::invalid(format!("state.{k}"), format!("{val}: {e}")))?;
                merged.insert(k.clone(), val.clone());
            }
        }
        Some(other) => {
            return Err(Error::invalid("state", format!("{other}; expected an object of state fields")));
        }
    }
    let state: E::State =
        serde_json::from_value(Value::Object(merged)).map_err(|e| Error::invalid("state", e.to_string()))?;
    let space = E::action_space(p);
    let action: Vec<f32> = match obj.get("action") {
        None => {
            return Err(Error::invalid("action", format!("missing; expected an action of {}", space.describe())));
        }
        Some(Value::Number(n)) => vec![n.as_f64().unwrap_or(f64::NAN) as f32],
        Some(Value::Array(a)) => a
            .iter()
            .map(|x| {
                x.as_f64().map(|f| f as f32).ok_or_else(|| Error::invalid("action", format!("{x} is not a number")))
            })
            .collect::<Result<_>>()?,
        // JSON has no NaN literal; accept the strings "NaN"/"nan" so that they are refused
        // by the space check with a clear message rather than a parse error.
        Some(Value::String(s)) if s.eq_ignore_ascii_case("nan") => vec![f32::NAN],
        Some(other) => {
            return Err(Error::invalid(
                "action",
                format!("{other}; expected a number or an array of numbers for {}", space.describe()),
            ));
        }
    };
    if action.len() != space.dim() {
        return Err(Error::Shape {
            what: "action".into(),
            expected: format!("{} number(s) for {}", space.dim(), space.describe()),
            got: format!("{}", action.len()),
        });
    }
    space.check(0, &action)?;
    Ok(Request { state, action, t, seed, env_index, episode })
}

/// Answer one request: the CPU reference step.
pub fn answer<E: Env>(req: &Request<E::State>, p: &E::Params) -> Value {
    let mut s = req.state;
    let mut rng = Rng::new(episode_key(req.seed, req.env_index, req.episode), req.t + 1);
    let out = E::step(&mut s, &req.action, &mut rng, p);
    let mut obs = vec![0.0; E::obs_dim(p)];
    E::observe(&s, p, &mut obs);
    respond::<E>(&s, &obs, out.reward, out.terminated, req.t + 1 >= E::max_episode_steps(p))
}

/// The output line.
pub fn respond<E: Env>(s: &E::State, obs: &[f32], reward: f32, terminated: bool, truncated: bool) -> Value {
    json!({ "state": s, "obs": obs, "reward": reward, "terminated": terminated, "truncated": truncated })
}

/// The same oracle answered by the GPU backend: a one-instance batch whose state, step count
/// and RNG key are set from each request.
pub struct GpuOracle<E: Env> {
    env: crate::sim::gpu::GpuVecEnv<E>,
}

impl<E: Env> GpuOracle<E> {
    pub fn new(ctx: std::sync::Arc<crate::sim::gpu::GpuContext>, name: &str, p: E::Params) -> Result<Self> {
        let batch =
            crate::sim::BatchConfig { num_envs: 1, seed: 0, obs: crate::envs::ObsMode::State, action_repeat: 1 };
        Ok(Self { env: crate::sim::gpu::GpuVecEnv::new(ctx, name, p, batch)? })
    }

    pub fn answer(&mut self, req: &Request<E::State>) -> Result<Value> {
        use crate::sim::VecEnv;
        self.env.set_rng_key(req.seed, req.env_index);
        let meta = crate::sim::Meta {
            episode: req.episode,
            t: req.t,
            ep_return: 0.0,
            stack: crate::render::StackView::START.0,
        };
        self.env.upload_states(&[req.state], &[meta])?;
        self.env.step(&req.action)?;
        let done = self.env.terminated()[0] != 0 || self.env.truncated()[0] != 0;
        let (state, obs) = if done {
            (self.env.final_states()[0], self.env.final_obs(0).to_vec())
        } else {
            (self.env.download_states()?.0[0], self.env.obs().to_vec())
        };
        Ok(respond::<E>(
            &state,
            &obs,
            self.env.rewards()[0],
            self.env.terminated()[0] != 0,
            self.env.truncated()[0] != 0,
        ))
    }
}
