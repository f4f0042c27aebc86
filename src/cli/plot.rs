//! `gpugym plot`: several runs on one chart, one colour per config; runs that differ only in
//! their seed are one group, drawn as the mean with a min-max band (rl-zoo's style).

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use gpugym::learn::run::plot::{Curve, Panel, draw, smooth, wall_seconds, window};
use gpugym::learn::run::{RunDir, read_metrics};
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum XAxis {
    /// Env decisions, all instances together (metrics.csv's `global_step`).
    Decisions,
    /// Physics steps: decisions times the config's `action_repeat`.
    Steps,
    /// Minutes of training (from `charts/SPS`).
    Wall,
}

#[derive(Args)]
pub struct PlotArgs {
    /// Run directories (each with config.toml and metrics.csv).
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, value_enum, default_value = "decisions")]
    x: XAxis,
    /// `return`, `metric` (the env's own: moon hits, landings) or any metrics.csv column.
    #[arg(long, default_value = "return")]
    y: String,
    /// A legend entry per group of runs, in the order their first run is given (instead of
    /// the config keys that tell the groups apart); give one per group.
    #[arg(long = "label", value_name = "TEXT")]
    labels: Vec<String>,
}

/// One run's points.
struct Run {
    /// Its config without the seed, as TOML: runs with the same one are a group.
    group: String,
    env: String,
    algo: String,
    points: Vec<(f64, f64)>,
}

pub fn run(a: PlotArgs) -> Result<()> {
    let key = match a.y.as_str() {
        "return" => "charts/episodic_return".to_string(),
        "metric" => "charts/episodic_metric".to_string(),
        k => k.to_string(),
    };
    let mut runs = Vec::new();
    for dir in &a.runs {
        let (run, cfg) = RunDir::open(dir)?;
        let m = read_metrics(&run.metrics_path())?;
        if !m.columns.contains(&key) {
            bail!("{}: metrics.csv has no column `{key}`; it has: {}", dir.display(), m.columns.join(", "));
        }
        let ys = m.series("global_step", &key);
        let xs: Vec<f64> = match a.x {
            XAxis::Decisions => ys.iter().map(|p| p.0).collect(),
            XAxis::Steps => ys.iter().map(|p| p.0 * cfg.env.action_repeat() as f64).collect(),
            XAxis::Wall => wall_seconds(&m).iter().map(|s| s / 60.0).collect(),
        };
        // Runs of one config with other seeds form a group.
        let mut unseeded = cfg.clone();
        unseeded.run.seed = 0;
        runs.push(Run {
            group: unseeded.to_toml()?,
            env: cfg.env.env.clone(),
            algo: cfg.algo.name().to_uppercase(),
            points: xs.into_iter().zip(ys.iter().map(|p| p.1)).collect(),
        });
    }
    let mut groups: Vec<(String, Vec<&Run>)> = Vec::new();
    for r in &runs {
        match groups.iter_mut().find(|(g, _)| *g == r.group) {
            Some((_, members)) => members.push(r),
            None => groups.push((r.group.clone(), vec![r])),
        }
    }
    let mut names = Names::of(&groups.iter().map(|(_, m)| m[0]).collect::<Vec<_>>())?;
    if !a.labels.is_empty() {
        if a.labels.len() != groups.len() {
            bail!(
                "--label: {} given; expected one per group of runs ({} groups: runs that differ only in their seed are one)",
                a.labels.len(),
                groups.len()
            );
        }
        names.labels = a.labels.iter().map(|l| clip(l, MAX_LABEL)).collect();
    }
    let curves: Vec<Curve> = groups
        .iter()
        .zip(&names.labels)
        .map(|((_, members), label)| {
            let label = label.clone();
            if members.len() == 1 {
                let raw = members[0].points.clone();
                return Curve { label, line: smooth(&raw, window(raw.len())), raw, band: Vec::new() };
            }
            let band = mean_band(members.iter().map(|r| &r.points[..]).collect());
            Curve {
                label: format!("{label} ({} seeds)", members.len()),
                line: band.iter().map(|b| (b.0, b.3)).collect(),
                raw: Vec::new(),
                band: band.iter().map(|b| (b.0, b.1, b.2)).collect(),
            }
        })
        .collect();
    let y_label = match a.y.as_str() {
        "return" => "episodic return".to_string(),
        "metric" => metric_label(&runs)?,
        k => k.to_string(),
    };
    let x_label = match a.x {
        XAxis::Decisions => "decisions (all instances)",
        XAxis::Steps => "physics steps (all instances)",
        XAxis::Wall => "minutes of training",
    };
    let title = format!("{}{} runs, {} configs", names.common, runs.len(), groups.len());
    let legend: Vec<String> = curves.iter().map(|c| c.label.clone()).collect();
    draw(&a.out, &title, x_label, &[Panel { y_label: y_label.clone(), curves }], None)?;
    eprintln!("wrote {} ({} runs in {} groups)", a.out.display(), runs.len(), groups.len());
    eprintln!("title: {title}; y: {y_label}; legend: {}", legend.join(" | "));
    Ok(())
}

/// What the chart says about its groups: what they share (in the title) and what differs
/// between them (each group's legend entry: the env and the algorithm where those differ,
/// then the config keys whose values differ, `key=value`).
struct Names {
    common: String,
    labels: Vec<String>,
}

impl Names {
    fn of(groups: &[&Run]) -> Result<Self> {
        let flat: Vec<BTreeMap<String, String>> = groups
            .iter()
            .map(|r| {
                let v: toml::Value = toml::from_str(&r.group)?;
                let mut out = BTreeMap::new();
                flatten("", &v, &mut out);
                Ok(out)
            })
            .collect::<Result<_>>()?;
        let all_same = |f: &dyn Fn(&Run) -> &str| groups.iter().all(|r| f(r) == f(groups[0]));
        let (same_env, same_algo) = (all_same(&|r| &r.env), all_same(&|r| &r.algo));
        let mut keys: Vec<&String> = flat.iter().flat_map(|m| m.keys()).collect();
        keys.sort();
        keys.dedup();
        // `env.env` and the algorithm's table are said by the env and algorithm names.
        let differing: Vec<&String> = keys
            .into_iter()
            .filter(|k| k.as_str() != "env.env")
            .filter(|k| flat.iter().any(|m| m.get(*k) != flat[0].get(*k)))
            .filter(|k| flat.iter().all(|m| m.contains_key(*k)))
            .collect();
        // Groups of different envs or algorithms are told apart by those names already.
        let told: Vec<Vec<bool>> =
            groups.iter().map(|a| groups.iter().map(|b| a.env != b.env || a.algo != b.algo).collect()).collect();
        let differing = telling_keys(&flat, differing, told);
        let short = |k: &str| -> String {
            let last = k.rsplit('.').next().unwrap_or(k);
            let clash = differing.iter().filter(|d| d.rsplit('.').next() == Some(last)).count() > 1;
            if clash { k.to_string() } else { last.to_string() }
        };
        let labels = groups
            .iter()
            .zip(&flat)
            .map(|(r, m)| {
                let mut parts = Vec::new();
                if !same_env {
                    parts.push(r.env.clone());
                }
                if !same_algo {
                    parts.push(r.algo.clone());
                }
                parts.extend(differing.iter().map(|k| format!("{}={}", short(k), compact(&m[*k]))));
                let label = if parts.is_empty() { format!("{} {}", r.env, r.algo) } else { parts.join(" ") };
                clip(&label, MAX_LABEL)
            })
            .collect();
        let mut common = String::new();
        if same_env {
            common.push_str(&format!("{} · ", groups[0].env));
        }
        if same_algo {
            common.push_str(&format!("{} · ", groups[0].algo));
        }
        Ok(Names { common, labels })
    }
}

/// Most characters of a legend entry: the widest fits in half the chart's width.
const MAX_LABEL: usize = 56;

/// A round integer as people write budgets: 2000000 as `2M`, 400000 as `400k`; other values
/// as they are.
fn compact(v: &str) -> String {
    match v.parse::<u64>() {
        Ok(n) if n >= 1_000_000 && n % 1_000_000 == 0 => format!("{}M", n / 1_000_000),
        Ok(n) if n >= 1_000 && n % 1_000 == 0 => format!("{}k", n / 1_000),
        _ => v.to_string(),
    }
}
/// Most config keys a legend entry names.
const MAX_KEYS: usize = 3;

/// Of the keys whose values differ between the groups, the few that tell apart the pairs
/// `apart` does not already separate: each next key the one that separates the most pairs of groups not yet told apart (the first
/// in order where they tie), until every pair is, or `MAX_KEYS` are chosen.
fn telling_keys<'a>(
    flat: &[BTreeMap<String, String>],
    mut left: Vec<&'a String>,
    mut apart: Vec<Vec<bool>>,
) -> Vec<&'a String> {
    let n = flat.len();
    let mut chosen = Vec::new();
    while chosen.len() < MAX_KEYS {
        let gain = |k: &String| {
            (0..n)
                .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
                .filter(|&(i, j)| !apart[i][j] && flat[i][k] != flat[j][k])
                .count()
        };
        let Some((best, g)) = left.iter().enumerate().map(|(i, k)| (i, gain(k))).rev().max_by_key(|&(_, g)| g) else {
            break;
        };
        if g == 0 {
            break;
        }
        let k = left.remove(best);
        for i in 0..n {
            for j in i + 1..n {
                apart[i][j] |= flat[i][k] != flat[j][k];
            }
        }
        chosen.push(k);
    }
    chosen
}

/// `s` cut to `max` characters, the cut marked with an ellipsis.
fn clip(s: &str, max: usize) -> String {
    if s.chars().count() <= max { s.to_string() } else { format!("{}…", s.chars().take(max - 1).collect::<String>()) }
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&key, x, out);
            }
        }
        toml::Value::String(s) => {
            out.insert(prefix.to_string(), s.clone());
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// The y axis of `--y metric`: the envs' own metric names ("hits per episode").
fn metric_label(runs: &[Run]) -> Result<String> {
    let mut names: Vec<String> = Vec::new();
    for r in runs {
        let name = gpugym::with_env!(r.env.as_str(), E => <E as gpugym::Env>::metric_name())?;
        let name = match name {
            Some(m) => format!("{m} per episode"),
            None => format!("episodic metric (none for {})", r.env),
        };
        if !names.contains(&name) {
            names.push(name);
        }
    }
    Ok(names.join(" / "))
}

/// Several runs' smoothed curves on a common x grid (where they all have data), linearly
/// interpolated: `(x, min, max, mean)`.
fn mean_band(runs: Vec<&[(f64, f64)]>) -> Vec<(f64, f64, f64, f64)> {
    let smoothed: Vec<Vec<(f64, f64)>> = runs.iter().map(|r| smooth(r, window(r.len()))).collect();
    let lo = smoothed.iter().filter_map(|r| r.first().map(|p| p.0)).fold(f64::MIN, f64::max);
    let hi = smoothed.iter().filter_map(|r| r.last().map(|p| p.0)).fold(f64::MAX, f64::min);
    if smoothed.iter().any(|r| r.is_empty()) || lo >= hi {
        return Vec::new();
    }
    let at = |r: &[(f64, f64)], x: f64| {
        let i = r.partition_point(|p| p.0 < x).clamp(1, r.len() - 1);
        let ((x0, y0), (x1, y1)) = (r[i - 1], r[i]);
        if x1 == x0 { y1 } else { y0 + (y1 - y0) * (x - x0) / (x1 - x0) }
    };
    (0..=200)
        .map(|k| {
            let x = lo + (hi - lo) * k as f64 / 200.0;
            let ys: Vec<f64> = smoothed.iter().map(|r| at(r, x)).collect();
            let (min, max) = ys.iter().fold((f64::MAX, f64::MIN), |(a, b), &y| (a.min(y), b.max(y)));
            (x, min, max, ys.iter().sum::<f64>() / ys.len() as f64)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(group: &str) -> Run {
        Run { group: group.to_string(), env: "moon".into(), algo: "PPO".into(), points: Vec::new() }
    }

    /// Four configs that differ in six keys, as the README's plot: each legend entry names at
    /// most three keys, the ones that tell the four apart, and stays short enough for the frame.
    #[test]
    fn a_legend_of_many_differing_keys_names_the_few_that_tell_the_runs_apart() {
        let group = |ent: bool, aux: f64, lr: f64, clip: f64, minibatches: u32, steps: u64| {
            run(&format!(
                "[ppo]\nanneal_ent = {ent}\naux_state_coef = {aux:?}\nlearning_rate = {lr:?}\n\
                 max_grad_norm = {clip:?}\n\
                 num_minibatches = {minibatches}\ntotal_timesteps = {steps}"
            ))
        };
        let groups = [
            group(true, 5.0, 5e-4, 5.0, 8, 1_000_000),
            group(true, 5.0, 5e-4, 5.0, 4, 1_000_000),
            group(false, 0.0, 2.5e-4, 0.5, 4, 400_000),
            group(false, 0.0, 2.5e-4, 0.5, 4, 2_000_000),
        ];
        let names = Names::of(&groups.iter().collect::<Vec<_>>()).unwrap();
        let distinct: std::collections::BTreeSet<&String> = names.labels.iter().collect();
        assert_eq!(distinct.len(), 4, "{:?}", names.labels);
        for l in &names.labels {
            assert!(l.split(' ').count() <= MAX_KEYS && l.chars().count() <= MAX_LABEL, "{l}");
        }
        // Two keys tell these four apart: the first that splits the most pairs, then the
        // minibatches (or the budget) for the pairs it leaves.
        assert_eq!(names.labels[0].split(' ').count(), 2, "{:?}", names.labels);
        assert_eq!(clip("abcdef", 4), "abc…");
    }

    /// The README's plot: three pixel runs and the state agent on another env. The env's name
    /// tells the state agent apart, so the keys go to the pixel runs, and no entry is cut.
    #[test]
    fn a_differing_env_counts_as_telling_its_group_apart() {
        let group = |env: &str, minibatches: u32, steps: u64| Run {
            env: env.into(),
            ..run(&format!("[env]\nenv = \"{env}\"\n[ppo]\nnum_minibatches = {minibatches}\ntotal_timesteps = {steps}"))
        };
        let groups = [
            group("pixel_lander", 8, 1_000_000),
            group("pixel_lander", 4, 1_000_000),
            group("pixel_lander", 4, 400_000),
            group("moon", 4, 2_000_000),
        ];
        let names = Names::of(&groups.iter().collect::<Vec<_>>()).unwrap();
        let distinct: std::collections::BTreeSet<&String> = names.labels.iter().collect();
        assert_eq!(distinct.len(), 4, "{:?}", names.labels);
        assert!(names.labels.iter().all(|l| !l.ends_with('…')), "{:?}", names.labels);
        assert_eq!(names.labels[0], "pixel_lander num_minibatches=8 total_timesteps=1M", "{:?}", names.labels);
        assert_eq!(names.labels[3], "moon num_minibatches=4 total_timesteps=2M", "{:?}", names.labels);
        assert_eq!((compact("400000"), compact("1234"), compact("0.5")), ("400k".into(), "1234".into(), "0.5".into()));
    }
}
