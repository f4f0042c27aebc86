//! NEAT's settings: the `[neat]` table. The knob names and meanings are neat-python's (its
//! `[NEAT]`, `[DefaultGenome]`, `[DefaultSpeciesSet]`, `[DefaultStagnation]` and
//! `[DefaultReproduction]` sections, whose names do not collide, flattened into one table),
//! so a neat-python config file's values carry over line by line. Defaults are those of
//! neat-python's example configs. Ours on top: `generations`, `episodes_per_genome`,
//! `fitness`.

use crate::error::{Error, Result};
pub use crate::learn::population::Fitness;
pub use crate::learn::population::network::{Aggregation, NodeActivation};
use serde::{Deserialize, Serialize};

/// A space-separated list, as neat-python writes `activation_options = tanh sigmoid`; a TOML
/// array of names is accepted too.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Options<T> {
    Words(String),
    List(Vec<T>),
}

impl<T: for<'de> Deserialize<'de> + Clone> Options<T> {
    pub fn resolve(&self, field: &str) -> Result<Vec<T>> {
        let v = match self {
            Options::List(v) => v.clone(),
            Options::Words(s) => s
                .split_whitespace()
                .map(|w| {
                    T::deserialize(serde::de::value::StrDeserializer::<serde::de::value::Error>::new(w))
                        .map_err(|e| Error::invalid(format!("neat.{field}"), format!("\"{w}\": {e}")))
                })
                .collect::<Result<_>>()?,
        };
        if v.is_empty() {
            return Err(Error::invalid(format!("neat.{field}"), "empty; expected at least one option"));
        }
        Ok(v)
    }
}

/// How a float attribute (bias, response, weight) is drawn, mutated and bounded: neat-python's
/// `<name>_init_mean`, `_init_stdev`, `_init_type`, `_max_value`, `_min_value`,
/// `_mutate_power`, `_mutate_rate`, `_replace_rate`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloatKnobs {
    pub init_mean: f64,
    pub init_stdev: f64,
    pub init_uniform: bool,
    pub max_value: f64,
    pub min_value: f64,
    pub mutate_power: f64,
    pub mutate_rate: f64,
    pub replace_rate: f64,
}

/// `[neat]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NeatConfig {
    // --- ours
    /// Generations to run (one batch run of the whole population each).
    pub generations: usize,
    /// Episodes each genome plays per generation, as that many instances of the batch
    /// (instance `i` plays genome `i / episodes_per_genome`); fitness is their mean.
    pub episodes_per_genome: usize,
    pub fitness: Fitness,

    // --- [NEAT]
    /// `max`, `min` or `mean`: how the population's fitnesses are reduced for the threshold.
    pub fitness_criterion: String,
    pub fitness_threshold: f64,
    /// Run all `generations` whatever the fitness (neat-python's default is to stop at the
    /// threshold; here it is on, so a config's budget is what it says).
    pub no_fitness_termination: bool,
    pub pop_size: usize,
    pub reset_on_extinction: bool,

    // --- [DefaultGenome]
    /// Checked against the env's observation width and action count when given.
    pub num_inputs: Option<usize>,
    pub num_outputs: Option<usize>,
    pub num_hidden: usize,
    /// Only feed-forward networks (`true`) are supported.
    pub feed_forward: bool,
    /// `unconnected`, `fs_neat_nohidden`, `fs_neat_hidden`, `full_nodirect`, `full_direct`,
    /// `partial_nodirect P`, `partial_direct P` (also neat-python's `fs_neat`, `full`,
    /// `partial P`, which mean the `nohidden`/`nodirect` forms).
    pub initial_connection: String,
    pub activation_default: String,
    pub activation_mutate_rate: f64,
    pub activation_options: Options<NodeActivation>,
    pub aggregation_default: String,
    pub aggregation_mutate_rate: f64,
    pub aggregation_options: Options<Aggregation>,
    pub bias_init_mean: f64,
    pub bias_init_stdev: f64,
    pub bias_init_type: String,
    pub bias_max_value: f64,
    pub bias_min_value: f64,
    pub bias_mutate_power: f64,
    pub bias_mutate_rate: f64,
    pub bias_replace_rate: f64,
    pub response_init_mean: f64,
    pub response_init_stdev: f64,
    pub response_init_type: String,
    pub response_max_value: f64,
    pub response_min_value: f64,
    pub response_mutate_power: f64,
    pub response_mutate_rate: f64,
    pub response_replace_rate: f64,
    pub weight_init_mean: f64,
    pub weight_init_stdev: f64,
    pub weight_init_type: String,
    pub weight_max_value: f64,
    pub weight_min_value: f64,
    pub weight_mutate_power: f64,
    pub weight_mutate_rate: f64,
    pub weight_replace_rate: f64,
    /// `true`, `false` or `random`.
    pub enabled_default: String,
    pub enabled_mutate_rate: f64,
    pub enabled_rate_to_true_add: f64,
    pub enabled_rate_to_false_add: f64,
    pub compatibility_disjoint_coefficient: f64,
    pub compatibility_weight_coefficient: f64,
    /// `auto` (= the disjoint coefficient) or a number.
    pub compatibility_excess_coefficient: toml::Value,
    pub compatibility_include_node_genes: bool,
    pub compatibility_enable_penalty: f64,
    pub conn_add_prob: f64,
    pub conn_delete_prob: f64,
    pub node_add_prob: f64,
    pub node_delete_prob: f64,
    pub single_structural_mutation: bool,
    /// `default` (= `single_structural_mutation`), `true` or `false`.
    pub structural_mutation_surer: String,

    // --- [DefaultSpeciesSet]
    pub compatibility_threshold: f64,

    // --- [DefaultStagnation]
    /// `max`, `min`, `mean` or `median` of a species' fitnesses.
    pub species_fitness_func: String,
    pub max_stagnation: usize,
    pub species_elitism: usize,

    // --- [DefaultReproduction]
    pub elitism: usize,
    pub survival_threshold: f64,
    pub min_species_size: usize,
    /// `smoothed` (neat-python's default) or `proportional`.
    pub spawn_method: String,
    /// `normalized` (neat-python's default) or `canonical`.
    pub fitness_sharing: String,
    pub interspecies_crossover_prob: f64,
}

impl Default for NeatConfig {
    fn default() -> Self {
        Self {
            generations: 50,
            episodes_per_genome: 1,
            fitness: Fitness::Return,
            fitness_criterion: "max".into(),
            fitness_threshold: f64::INFINITY,
            no_fitness_termination: true,
            pop_size: 150,
            reset_on_extinction: true,
            num_inputs: None,
            num_outputs: None,
            num_hidden: 0,
            feed_forward: true,
            initial_connection: "full_direct".into(),
            activation_default: "tanh".into(),
            activation_mutate_rate: 0.0,
            activation_options: Options::Words("tanh".into()),
            aggregation_default: "sum".into(),
            aggregation_mutate_rate: 0.0,
            aggregation_options: Options::Words("sum".into()),
            bias_init_mean: 0.0,
            bias_init_stdev: 1.0,
            bias_init_type: "gaussian".into(),
            bias_max_value: 30.0,
            bias_min_value: -30.0,
            bias_mutate_power: 0.5,
            bias_mutate_rate: 0.7,
            bias_replace_rate: 0.1,
            response_init_mean: 1.0,
            response_init_stdev: 0.0,
            response_init_type: "gaussian".into(),
            response_max_value: 30.0,
            response_min_value: -30.0,
            response_mutate_power: 0.0,
            response_mutate_rate: 0.0,
            response_replace_rate: 0.0,
            weight_init_mean: 0.0,
            weight_init_stdev: 1.0,
            weight_init_type: "gaussian".into(),
            weight_max_value: 30.0,
            weight_min_value: -30.0,
            weight_mutate_power: 0.5,
            weight_mutate_rate: 0.8,
            weight_replace_rate: 0.1,
            enabled_default: "true".into(),
            enabled_mutate_rate: 0.01,
            enabled_rate_to_true_add: 0.0,
            enabled_rate_to_false_add: 0.0,
            compatibility_disjoint_coefficient: 1.0,
            compatibility_weight_coefficient: 0.5,
            compatibility_excess_coefficient: toml::Value::String("auto".into()),
            compatibility_include_node_genes: true,
            compatibility_enable_penalty: 1.0,
            conn_add_prob: 0.5,
            conn_delete_prob: 0.5,
            node_add_prob: 0.2,
            node_delete_prob: 0.2,
            single_structural_mutation: false,
            structural_mutation_surer: "default".into(),
            compatibility_threshold: 3.0,
            species_fitness_func: "max".into(),
            max_stagnation: 20,
            species_elitism: 2,
            elitism: 2,
            survival_threshold: 0.2,
            min_species_size: 2,
            spawn_method: "smoothed".into(),
            fitness_sharing: "normalized".into(),
            interspecies_crossover_prob: 0.0,
        }
    }
}

/// Which initial connections a new genome gets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InitialConnection {
    Unconnected,
    /// One random input to every output (and, `hidden`, every hidden node).
    FsNeat {
        hidden: bool,
    },
    /// Inputs to hidden to outputs; `direct`: inputs to outputs as well.
    Full {
        direct: bool,
    },
    /// A random fraction of the `Full` set.
    Partial {
        direct: bool,
        fraction: f64,
    },
}

/// How a species' fitnesses, or the population's, are reduced to one number.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reduce {
    Max,
    Min,
    Mean,
    Median,
}

impl Reduce {
    pub fn apply(self, xs: &[f64]) -> f64 {
        match self {
            Reduce::Max => xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            Reduce::Min => xs.iter().copied().fold(f64::INFINITY, f64::min),
            Reduce::Mean => xs.iter().sum::<f64>() / xs.len().max(1) as f64,
            Reduce::Median => {
                let mut v = xs.to_vec();
                v.sort_by(f64::total_cmp);
                if v.is_empty() { 0.0 } else { v[(v.len() - 1) / 2].midpoint(v[v.len() / 2]) }
            }
        }
    }
}

/// The string knobs parsed once, with every value checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Resolved {
    pub initial_connection: InitialConnection,
    pub activation_default: Option<NodeActivation>,
    pub activation_options: Vec<NodeActivation>,
    pub aggregation_default: Option<Aggregation>,
    pub aggregation_options: Vec<Aggregation>,
    pub bias: FloatKnobs,
    pub response: FloatKnobs,
    pub weight: FloatKnobs,
    /// `None`: random.
    pub enabled_default: Option<bool>,
    pub excess_coefficient: f64,
    pub structural_surer: bool,
    pub species_fitness: Reduce,
    pub fitness_criterion: Reduce,
    pub proportional_spawn: bool,
    pub canonical_sharing: bool,
}

impl NeatConfig {
    /// Instances of the batch: the population times its episodes.
    pub fn num_envs(&self) -> usize {
        self.pop_size * self.episodes_per_genome
    }

    pub fn validate(&self) -> Result<()> {
        self.resolve().map(|_| ())
    }

    /// `num_inputs` / `num_outputs`, where given, against what `env` needs: `(observation
    /// width, outputs for its action space)`.
    pub fn check_pins(&self, (inputs, outputs): (usize, usize), env: &str) -> Result<()> {
        for (field, given, want, what) in [
            ("num_inputs", self.num_inputs, inputs, "observation width"),
            (
                "num_outputs",
                self.num_outputs,
                outputs,
                "outputs its action space needs (one per discrete action or box dimension)",
            ),
        ] {
            if let Some(n) = given.filter(|&n| n != want) {
                return Err(Error::invalid(
                    format!("neat.{field}"),
                    format!("{n}, but {env}'s {what} is {want} (leave it out to take the env's)"),
                ));
            }
        }
        Ok(())
    }

    /// Parse and check every knob (each error names its field and what was expected).
    pub fn resolve(&self) -> Result<Resolved> {
        let bad = |f: &str, m: String| Error::invalid(format!("neat.{f}"), m);
        if self.generations == 0 {
            return Err(bad("generations", "0; expected >= 1".into()));
        }
        if self.pop_size < 2 {
            return Err(bad("pop_size", format!("{}; expected >= 2", self.pop_size)));
        }
        if !(1..=1024).contains(&self.episodes_per_genome) {
            return Err(bad("episodes_per_genome", format!("{}; expected 1 to 1024", self.episodes_per_genome)));
        }
        if self.pop_size.checked_mul(self.episodes_per_genome).is_none_or(|n| n > 1 << 22) {
            return Err(bad("pop_size", "times episodes_per_genome: expected at most 4194304 instances".into()));
        }
        if !self.feed_forward {
            return Err(bad("feed_forward", "false; only feed-forward networks are supported (true)".into()));
        }
        if self.num_hidden > 1024 {
            return Err(bad("num_hidden", format!("{}; expected at most 1024", self.num_hidden)));
        }
        let words: Vec<&str> = self.initial_connection.split_whitespace().collect();
        let fraction = |w: Option<&&str>| -> Result<f64> {
            let p = w.and_then(|w| w.parse::<f64>().ok()).filter(|p| (0.0..=1.0).contains(p));
            p.ok_or_else(|| {
                bad(
                    "initial_connection",
                    format!("\"{}\": expected a fraction in [0, 1] after the name", self.initial_connection),
                )
            })
        };
        let initial_connection = match words.first().copied().unwrap_or("") {
            "unconnected" => InitialConnection::Unconnected,
            "fs_neat" | "fs_neat_nohidden" => InitialConnection::FsNeat { hidden: false },
            "fs_neat_hidden" => InitialConnection::FsNeat { hidden: true },
            "full" | "full_nodirect" => InitialConnection::Full { direct: false },
            "full_direct" => InitialConnection::Full { direct: true },
            "partial" | "partial_nodirect" => {
                InitialConnection::Partial { direct: false, fraction: fraction(words.get(1))? }
            }
            "partial_direct" => InitialConnection::Partial { direct: true, fraction: fraction(words.get(1))? },
            other => {
                return Err(bad(
                    "initial_connection",
                    format!(
                        "\"{other}\"; expected unconnected, fs_neat_nohidden, fs_neat_hidden, full_nodirect, full_direct, partial_nodirect P or partial_direct P"
                    ),
                ));
            }
        };
        let activation_options = self.activation_options.resolve("activation_options")?;
        let aggregation_options = self.aggregation_options.resolve("aggregation_options")?;
        // `random` / `none`: each new node draws one of the options.
        let pick = |v: &str| (!matches!(v, "random" | "none")).then(|| v.to_string());
        let activation_default = match pick(&self.activation_default) {
            None => None,
            Some(w) => {
                let a = Options::<NodeActivation>::Words(w.clone()).resolve("activation_default")?[0];
                if !activation_options.contains(&a) {
                    return Err(bad("activation_default", format!("\"{w}\" is not among activation_options")));
                }
                Some(a)
            }
        };
        let aggregation_default = match pick(&self.aggregation_default) {
            None => None,
            Some(w) => {
                let a = Options::<Aggregation>::Words(w.clone()).resolve("aggregation_default")?[0];
                if !aggregation_options.contains(&a) {
                    return Err(bad("aggregation_default", format!("\"{w}\" is not among aggregation_options")));
                }
                Some(a)
            }
        };
        let knobs = |name: &str, v: [f64; 7], init_type: &str| -> Result<FloatKnobs> {
            let [init_mean, init_stdev, max_value, min_value, mutate_power, mutate_rate, replace_rate] = v;
            for (f, x) in [("init_mean", init_mean), ("max_value", max_value), ("min_value", min_value)] {
                if !x.is_finite() {
                    return Err(bad(&format!("{name}_{f}"), format!("{x}; expected a finite number")));
                }
            }
            for (f, x) in [("init_stdev", init_stdev), ("mutate_power", mutate_power)] {
                if !(x.is_finite() && x >= 0.0) {
                    return Err(bad(&format!("{name}_{f}"), format!("{x}; expected a finite value >= 0")));
                }
            }
            for (f, x) in [("mutate_rate", mutate_rate), ("replace_rate", replace_rate)] {
                if !(0.0..=1.0).contains(&x) {
                    return Err(bad(&format!("{name}_{f}"), format!("{x}; expected a probability in [0, 1]")));
                }
            }
            if max_value < min_value {
                return Err(bad(&format!("{name}_max_value"), format!("{max_value} < {name}_min_value {min_value}")));
            }
            let t = init_type.to_ascii_lowercase();
            let init_uniform = if t.contains("gauss") || t.contains("normal") {
                false
            } else if t.contains("uniform") {
                true
            } else {
                return Err(bad(
                    &format!("{name}_init_type"),
                    format!("\"{init_type}\"; expected gaussian or uniform"),
                ));
            };
            Ok(FloatKnobs {
                init_mean,
                init_stdev,
                init_uniform,
                max_value,
                min_value,
                mutate_power,
                mutate_rate,
                replace_rate,
            })
        };
        let bias = knobs(
            "bias",
            [
                self.bias_init_mean,
                self.bias_init_stdev,
                self.bias_max_value,
                self.bias_min_value,
                self.bias_mutate_power,
                self.bias_mutate_rate,
                self.bias_replace_rate,
            ],
            &self.bias_init_type,
        )?;
        let response = knobs(
            "response",
            [
                self.response_init_mean,
                self.response_init_stdev,
                self.response_max_value,
                self.response_min_value,
                self.response_mutate_power,
                self.response_mutate_rate,
                self.response_replace_rate,
            ],
            &self.response_init_type,
        )?;
        let weight = knobs(
            "weight",
            [
                self.weight_init_mean,
                self.weight_init_stdev,
                self.weight_max_value,
                self.weight_min_value,
                self.weight_mutate_power,
                self.weight_mutate_rate,
                self.weight_replace_rate,
            ],
            &self.weight_init_type,
        )?;
        let enabled_default = match self.enabled_default.to_ascii_lowercase().as_str() {
            "1" | "on" | "yes" | "true" => Some(true),
            "0" | "off" | "no" | "false" => Some(false),
            "random" | "none" => None,
            other => return Err(bad("enabled_default", format!("\"{other}\"; expected true, false or random"))),
        };
        for (f, x) in [
            ("activation_mutate_rate", self.activation_mutate_rate),
            ("aggregation_mutate_rate", self.aggregation_mutate_rate),
            ("enabled_mutate_rate", self.enabled_mutate_rate),
            ("enabled_rate_to_true_add", self.enabled_rate_to_true_add),
            ("enabled_rate_to_false_add", self.enabled_rate_to_false_add),
            ("conn_add_prob", self.conn_add_prob),
            ("conn_delete_prob", self.conn_delete_prob),
            ("node_add_prob", self.node_add_prob),
            ("node_delete_prob", self.node_delete_prob),
            ("survival_threshold", self.survival_threshold),
            ("interspecies_crossover_prob", self.interspecies_crossover_prob),
        ] {
            if !(0.0..=1.0).contains(&x) {
                return Err(bad(f, format!("{x}; expected a probability in [0, 1]")));
            }
        }
        for (f, x) in [
            ("compatibility_disjoint_coefficient", self.compatibility_disjoint_coefficient),
            ("compatibility_weight_coefficient", self.compatibility_weight_coefficient),
            ("compatibility_enable_penalty", self.compatibility_enable_penalty),
            ("compatibility_threshold", self.compatibility_threshold),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(bad(f, format!("{x}; expected a finite value >= 0")));
            }
        }
        let excess_coefficient = match &self.compatibility_excess_coefficient {
            toml::Value::String(s) if s == "auto" => self.compatibility_disjoint_coefficient,
            toml::Value::Float(x) if x.is_finite() && *x >= 0.0 => *x,
            toml::Value::Integer(x) if *x >= 0 => *x as f64,
            toml::Value::String(s) if s.parse::<f64>().is_ok_and(|x| x.is_finite() && x >= 0.0) => {
                s.parse().unwrap_or(0.0)
            }
            other => {
                return Err(bad(
                    "compatibility_excess_coefficient",
                    format!("{other}; expected \"auto\" or a number >= 0"),
                ));
            }
        };
        let structural_surer = match self.structural_mutation_surer.to_ascii_lowercase().as_str() {
            "default" => self.single_structural_mutation,
            "1" | "yes" | "true" | "on" => true,
            "0" | "no" | "false" | "off" => false,
            other => {
                return Err(bad("structural_mutation_surer", format!("\"{other}\"; expected default, true or false")));
            }
        };
        let reduce = |f: &str, v: &str, median: bool| -> Result<Reduce> {
            Ok(match v {
                "max" => Reduce::Max,
                "min" => Reduce::Min,
                "mean" => Reduce::Mean,
                "median" if median => Reduce::Median,
                _ => {
                    let expected = if median { "max, min, mean or median" } else { "max or mean" };
                    return Err(bad(f, format!("\"{v}\"; expected {expected}")));
                }
            })
        };
        let species_fitness = reduce("species_fitness_func", &self.species_fitness_func, true)?;
        let fitness_criterion = reduce("fitness_criterion", &self.fitness_criterion, false)?;
        if fitness_criterion == Reduce::Min {
            return Err(bad(
                "fitness_criterion",
                "\"min\"; fitness is a return here, higher is better: max or mean".into(),
            ));
        }
        if self.fitness_threshold.is_nan() {
            return Err(bad("fitness_threshold", "NaN; expected a number".into()));
        }
        let proportional_spawn = match self.spawn_method.as_str() {
            "smoothed" => false,
            "proportional" => true,
            other => return Err(bad("spawn_method", format!("\"{other}\"; expected smoothed or proportional"))),
        };
        let canonical_sharing = match self.fitness_sharing.as_str() {
            "normalized" => false,
            "canonical" => true,
            other => return Err(bad("fitness_sharing", format!("\"{other}\"; expected normalized or canonical"))),
        };
        if self.min_species_size == 0 {
            return Err(bad("min_species_size", "0; expected >= 1".into()));
        }
        if self.elitism.max(self.min_species_size) > self.pop_size {
            return Err(bad(
                "elitism",
                format!("{} (or min_species_size) exceeds pop_size {}", self.elitism, self.pop_size),
            ));
        }
        Ok(Resolved {
            initial_connection,
            activation_default,
            activation_options,
            aggregation_default,
            aggregation_options,
            bias,
            response,
            weight,
            enabled_default,
            excess_coefficient,
            structural_surer,
            species_fitness,
            fitness_criterion,
            proportional_spawn,
            canonical_sharing,
        })
    }
}

/// The sections of a neat-python config file whose knobs `[neat]` takes.
const NEAT_PYTHON_SECTIONS: &[&str] =
    &["NEAT", "DefaultGenome", "DefaultSpeciesSet", "DefaultStagnation", "DefaultReproduction"];

impl NeatConfig {
    /// A neat-python config file (its INI text) as a `[neat]` table: every knob under its
    /// own name, typed as `[neat]` types it (neat-python's `True` / `1` / `yes` booleans
    /// read as such); `generations`, `episodes_per_genome` and `fitness` keep their defaults.
    /// A section or knob this implementation does not have is an error naming it.
    pub fn from_neat_python(text: &str) -> Result<NeatConfig> {
        let defaults = toml::Value::try_from(NeatConfig::default())
            .map_err(|e| Error::Config(format!("the [neat] defaults: {e}")))?;
        let defaults = defaults.as_table().cloned().unwrap_or_default();
        let mut table = toml::Table::new();
        let mut section: Option<String> = None;
        for (n, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
                continue;
            }
            let at = |m: String| Error::Config(format!("neat-python config, line {}: {m}", n + 1));
            if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                if !NEAT_PYTHON_SECTIONS.contains(&name) {
                    return Err(at(format!("section [{name}]; expected one of {NEAT_PYTHON_SECTIONS:?}")));
                }
                section = Some(name.to_string());
                continue;
            }
            let Some(sec) = &section else {
                return Err(at(format!("`{line}` before any [section]")));
            };
            let (key, value) = line
                .split_once('=')
                .or_else(|| line.split_once(':'))
                .ok_or_else(|| at(format!("`{line}`; expected key = value")))?;
            let (key, value) = (key.trim(), value.trim());
            let typed = match (key, defaults.get(key)) {
                ("num_inputs" | "num_outputs", _) | (_, Some(toml::Value::Integer(_))) => toml::Value::Integer(
                    value.parse().map_err(|_| at(format!("{key} = {value}: expected an integer")))?,
                ),
                (_, Some(toml::Value::Float(_))) => {
                    toml::Value::Float(value.parse().map_err(|_| at(format!("{key} = {value}: expected a number")))?)
                }
                (_, Some(toml::Value::Boolean(_))) => toml::Value::Boolean(match value.to_ascii_lowercase().as_str() {
                    "1" | "true" | "yes" | "on" => true,
                    "0" | "false" | "no" | "off" => false,
                    _ => return Err(at(format!("{key} = {value}: expected True or False"))),
                }),
                // neat-python writes this one as a boolean (or `random`).
                ("enabled_default", _) => toml::Value::String(value.to_ascii_lowercase()),
                (_, Some(_)) => toml::Value::String(value.to_string()),
                (_, None) => {
                    return Err(at(format!(
                        "[{sec}] {key} has no counterpart in [neat] (feed-forward NEAT with a fixed compatibility threshold)"
                    )));
                }
            };
            table.insert(key.to_string(), typed);
        }
        let cfg: NeatConfig = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| Error::Config(format!("neat-python config: {}", e.message())))?;
        cfg.validate()?;
        Ok(cfg)
    }
}
