//! NEAT (Stanley and Miikkulainen 2002) with neat-python's semantics and knob names,
//! evaluated on the batch: a generation is one batch run ([`population::play`]) in which
//! instance `i` plays genome `i / episodes_per_genome` (genomes in key order), each network
//! compiled once per generation ([`network::Network`]) and run on the host.
//!
//! Read top to bottom: [`Neat::open`] (fresh, or the whole pool from a checkpoint), then
//! [`Neat::iterate`] (compile, evaluate, record the best, reproduce and speciate).

use crate::learn::config::neat as config;
pub mod draw;
pub mod genome;
pub mod phenotype;
pub mod species;

use crate::envs::ActionSpace;
use crate::error::{Error, Result};
use crate::learn::config::{AlgoConfig, TrainConfig};
use crate::learn::core::device::SimBackend;
use crate::learn::core::policy::Policy;
use crate::learn::core::seed::{generation_env_seed, iteration_rng};
use crate::learn::population::network::{Network, NetworkPolicy, Networks};
use crate::learn::population::{self, gpu, output_width};
use crate::learn::run::Metrics;
use crate::learn::run::checkpoint::{Checkpoint, LearnerState};
use crate::learn::trainer::Trainer;
use crate::sim::VecEnv;
use config::{NeatConfig, Resolved};
use genome::{Genome, GenomeCtx};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use species::Pool;
use std::path::{Path, PathBuf};

/// Counters a checkpoint keeps besides the pool.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct Counters {
    global_step: u64,
    seed: u64,
    /// The fitness criterion met `fitness_threshold` (with `no_fitness_termination = false`).
    solved: bool,
}

/// The NEAT trainer.
pub struct Neat {
    cfg: NeatConfig,
    knobs: Resolved,
    env: Box<dyn VecEnv>,
    space: ActionSpace,
    pool: Pool,
    counters: Counters,
    pins: (usize, usize),
    run_seed: u32,
    env_name: String,
}

impl Neat {
    pub fn open(cfg: &TrainConfig, sim: &SimBackend, ck: Option<&Checkpoint>) -> Result<Self> {
        let AlgoConfig::Neat(c) = &cfg.algo else {
            return Err(Error::Config(format!("[{}] is not the NEAT table", cfg.algo.name())));
        };
        let knobs = c.resolve()?;
        let env = sim.make(&cfg.env, c.num_envs(), cfg.run.seed as u32)?;
        if env.obs_mode().pixels() {
            return Err(Error::Config(format!(
                "[neat] evolves networks on state observations; {} runs in {} mode (env.obs = \"state\")",
                cfg.env.env,
                env.obs_mode().name()
            )));
        }
        if c.fitness == config::Fitness::Metric && env.metric_name().is_none() {
            return Err(Error::invalid(
                "neat.fitness",
                format!("\"metric\", but {} has no metric; use \"return\"", cfg.env.env),
            ));
        }
        let space = env.action_space().clone();
        let pins = (env.obs_dim(), output_width(&space));
        c.check_pins(pins, &cfg.env.env)?;
        let (pool, counters) = match ck {
            Some(ck) => {
                let st = &ck.learner.state;
                let read = |k: &str| {
                    st.get(k).cloned().ok_or_else(|| Error::Config(format!("the checkpoint's NEAT state has no `{k}`")))
                };
                let counters: Counters = serde_json::from_value(read("counters")?)
                    .map_err(|e| Error::Config(format!("the checkpoint's NEAT counters: {e}")))?;
                let mut pool: Pool = serde_json::from_value(read("pool")?)
                    .map_err(|e| Error::Config(format!("the checkpoint's NEAT population: {e}")))?;
                pool.innovations.reindex();
                check_pool(&pool, c, pins)?;
                (pool, counters)
            }
            None => {
                let ctx = GenomeCtx::new(c, &knobs, pins.0, pins.1);
                let mut rng = StdRng::seed_from_u64(cfg.run.seed ^ 0x4E45_4154);
                (Pool::new(&ctx, &mut rng), Counters { seed: cfg.run.seed, ..Counters::default() })
            }
        };
        Ok(Self {
            cfg: c.as_ref().clone(),
            knobs,
            env,
            space,
            pool,
            counters,
            pins,
            run_seed: cfg.run.seed as u32,
            env_name: cfg.env.env.clone(),
        })
    }

    fn ctx(&self) -> GenomeCtx<'_> {
        GenomeCtx::new(&self.cfg, &self.knobs, self.pins.0, self.pins.1)
    }

    pub fn iterate(&mut self) -> Result<Metrics> {
        let start = std::time::Instant::now();
        let generation = self.pool.generation;
        let c = GenomeCtx::new(&self.cfg, &self.knobs, self.pins.0, self.pins.1);
        let nets: Vec<Network> = self.pool.genomes.values().map(|g| Network::compile(g, &c)).collect();
        // Fresh episodes every generation, the same for every run of this seed.
        self.env.reseed(generation_env_seed(self.run_seed, generation as u32));
        let per = self.cfg.episodes_per_genome;
        // On a GPU batch the networks run there too, between its steps (the WGSL kernel);
        // on the CPU, in plain Rust.
        let g = match self.env.device().map(|d| d.context().clone()) {
            Some(ctx) => {
                let device = gpu::DeviceNetworks::new(ctx, &nets, per, &self.space)?;
                gpu::play_device(self.env.as_mut(), &device, self.cfg.fitness)?
            }
            None => population::play(self.env.as_mut(), &Networks(nets), per, self.cfg.fitness)?,
        };
        for (genome, &f) in self.pool.genomes.values_mut().zip(&g.fitness) {
            genome.fitness = Some(f);
        }
        let best = self.pool.genomes.values().fold(None::<&Genome>, |b, x| match b {
            Some(b) if b.fitness >= x.fitness => Some(b),
            _ => Some(x),
        });
        let best = best.expect("a population of at least two").clone();
        if self.pool.best.as_ref().is_none_or(|b| best.fitness > b.fitness) {
            self.pool.best = Some(best.clone());
        }
        let criterion = self.knobs.fitness_criterion.apply(&g.fitness);
        if !self.cfg.no_fitness_termination && criterion >= self.cfg.fitness_threshold {
            self.counters.solved = true;
        }
        let species_before = self.pool.species.len();
        let mut rng = iteration_rng(self.counters.seed, generation as u64 + 1);
        let dropped = self.pool.reproduce(&c, &mut rng)?;
        self.counters.global_step += g.decisions;
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let (nodes, conns) = best.size();
        let mut values = population::chart_values(&g, start.elapsed().as_secs_f64());
        values.extend([
            ("neat/fitness_best", best.fitness.unwrap_or(f64::NAN)),
            ("neat/fitness_mean", mean(&g.fitness)),
            ("neat/fitness_best_ever", self.pool.best.as_ref().and_then(|b| b.fitness).unwrap_or(f64::NAN)),
            ("neat/species", species_before as f64),
            ("neat/species_stagnant", dropped as f64),
            ("neat/best_nodes", nodes as f64),
            ("neat/best_connections", conns as f64),
            ("neat/innovations", self.pool.innovations.counter as f64),
        ]);
        Ok(Metrics { global_step: self.counters.global_step, update: self.pool.generation, values })
    }

    /// The fittest genome evaluated so far (before the first generation: the first genome).
    pub fn best(&self) -> &Genome {
        self.pool.best.as_ref().or_else(|| self.pool.genomes.values().next()).expect("a population of at least two")
    }

    /// The population about to be evaluated, in key order.
    pub fn genomes(&self) -> impl Iterator<Item = &Genome> {
        self.pool.genomes.values()
    }

    pub fn species_count(&self) -> usize {
        self.pool.species.len()
    }
}

/// A checkpoint's pool fits this config: its size, pins and structure.
fn check_pool(pool: &Pool, c: &NeatConfig, (ni, no): (usize, usize)) -> Result<()> {
    let bad = |m: String| Err(Error::Config(format!("the checkpoint's NEAT population {m}")));
    if pool.genomes.len() != c.pop_size {
        return bad(format!("has {} genomes; the config's pop_size is {}", pool.genomes.len(), c.pop_size));
    }
    for g in pool.genomes.values().chain(pool.best.as_ref()) {
        if (0..no as i64).any(|o| !g.nodes.contains_key(&o)) {
            return bad(format!("genome {} lacks an output node of {no}", g.key));
        }
        for x in g.conns.values() {
            let known = |k: i64| (k < 0 && k >= -(ni as i64)) || g.nodes.contains_key(&k);
            if !known(x.input) || !g.nodes.contains_key(&x.output) || !x.weight.is_finite() {
                return bad(format!(
                    "genome {} has a connection ({}, {}) this env's {ni} inputs cannot hold",
                    g.key, x.input, x.output
                ));
            }
        }
    }
    Ok(())
}

impl Trainer for Neat {
    fn algorithm(&self) -> &'static str {
        "neat"
    }
    fn iterate(&mut self) -> Result<Metrics> {
        Neat::iterate(self)
    }
    fn iteration(&self) -> usize {
        self.pool.generation
    }
    fn global_step(&self) -> u64 {
        self.counters.global_step
    }
    fn finished(&self) -> bool {
        self.counters.solved || self.pool.generation >= self.cfg.generations
    }
    fn save(&self) -> Result<LearnerState> {
        let err = |e: serde_json::Error| Error::Config(format!("the NEAT state: {e}"));
        Ok(LearnerState {
            state: serde_json::json!({
                "counters": serde_json::to_value(&self.counters).map_err(err)?,
                "pool": serde_json::to_value(&self.pool).map_err(err)?,
            }),
            parts: Vec::new(),
        })
    }
    fn policy(&self) -> Result<Box<dyn Policy>> {
        Ok(Box::new(NetworkPolicy { net: Network::compile(self.best(), &self.ctx()), space: self.space.clone() }))
    }
    fn total_steps(&self) -> Option<u64> {
        Some(population::budget(self.env.as_ref(), self.cfg.generations))
    }
    fn notes(&self) -> Vec<String> {
        vec![format!(
            "neat: population {} x {} episodes = {} instances, {} inputs, {} outputs, {} species; networks {}",
            self.cfg.pop_size,
            self.cfg.episodes_per_genome,
            self.cfg.num_envs(),
            self.pins.0,
            self.pins.1,
            self.pool.species.len(),
            if self.env.device().is_some() { "on the batch's GPU (WGSL, between its steps)" } else { "on the host" }
        )]
    }
    fn write_artifacts(&self, dir: &Path) -> Result<Vec<PathBuf>> {
        let best = self.best();
        let json = dir.join("best_genome.json");
        let text = serde_json::to_string_pretty(best).map_err(|e| Error::Config(format!("the best genome: {e}")))?;
        crate::learn::run::checkpoint::write_atomic(&json, text.as_bytes())?;
        let png = dir.join("network.png");
        let title = format!(
            "{} · NEAT best genome {} · fitness {:.2}",
            self.env_name,
            best.key,
            best.fitness.unwrap_or(f64::NAN)
        );
        draw::draw_network(best, &self.ctx(), &title, &png)?;
        Ok(vec![png, json])
    }
}
