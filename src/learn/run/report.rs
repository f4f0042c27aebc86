//! `report.html`: one self-contained page per run (no files beside it, no scripts, no network),
//! the page a person opens to see what a run did: what ran, for how long, its curves, its
//! evaluations, an episode and the config.

use crate::error::{Error, Result};
use crate::learn::config::TrainConfig;
use crate::learn::run::eval::EvalReport;
use crate::learn::run::{RunDir, TIME_KEY, read_metrics};
use base64::Engine;
use std::fmt::Write;
use std::path::PathBuf;

/// Write `report.html` into the run directory from what is there (`config.toml`,
/// `metrics.csv`, `curve.png`, `episode.gif`) and the evaluations given.
pub fn write_report(run: &RunDir, cfg: &TrainConfig, evals: &[EvalReport]) -> Result<PathBuf> {
    let m = read_metrics(&run.metrics_path())?;
    let metric = crate::with_env!(cfg.env.env.as_str(), E => <E as crate::Env>::metric_name())?;
    let title = format!("{} · {} · seed {}", cfg.env.env, cfg.algo.name().to_uppercase(), cfg.run.seed);
    let last = |key: &str| m.series("global_step", key).iter().rev().map(|p| p.1).find(|v| v.is_finite());
    let steps = m.series("global_step", "update").last().map(|p| p.0).unwrap_or(0.0);
    let seconds = crate::learn::run::plot::wall_seconds(&m).last().copied().unwrap_or(0.0);

    let mut h = String::new();
    let w = &mut h;
    // `write!` into a String cannot fail.
    let _ = write!(
        w,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\n<style>{STYLE}</style></head><body>\n<h1>{}</h1>\n<p class=\"dir\">{}</p>\n",
        esc(&title),
        esc(&title),
        esc(&run.path.display().to_string())
    );
    w.push_str("<h2>Run</h2>\n<table>");
    let mut row = |k: &str, v: String| {
        let _ = write!(w, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(&v));
    };
    row("algorithm", cfg.algo.name().to_uppercase());
    row(
        "env",
        format!("{} ({} instances, action repeat {})", cfg.env.env, cfg.algo.num_envs(), cfg.env.action_repeat()),
    );
    let physics = steps * cfg.env.action_repeat() as f64;
    match cfg.algo.generations() {
        Some(total) => {
            let done = m.series("global_step", "update").last().map(|p| p.1).unwrap_or(0.0);
            row("generations", format!("{done:.0} of at most {total}"));
            row("decisions", format!("{steps:.0} ({} physics steps)", crate::learn::run::plot::tick(physics)));
        }
        None => row(
            "decisions",
            format!(
                "{steps:.0} of {} ({} physics steps)",
                cfg.algo.total_steps(),
                crate::learn::run::plot::tick(physics)
            ),
        ),
    }
    row("wall time", crate::learn::run::plot::clock_label(seconds));
    if let Some(sps) = last("charts/SPS") {
        row("decisions/s (last iteration)", format!("{sps:.0}"));
    }
    if let Some(r) = last("charts/episodic_return") {
        row("episodic return (last iteration)", format!("{r:.2}"));
    }
    if let (Some(k), Some(x)) = (metric, last("charts/episodic_metric")) {
        row(&format!("{k} per episode (last iteration)"), format!("{x:.2}"));
    }
    w.push_str("</table>\n");

    let curve = run.path.join("curve.png");
    if curve.exists() {
        let _ = write!(
            w,
            "<h2>Learning curve</h2>\n<img class=\"curve\" alt=\"learning curve\" src=\"{}\">\n",
            data_url(&curve, "image/png")?
        );
    }
    let network = run.path.join("network.png");
    if network.exists() {
        let _ = write!(
            w,
            "<h2>Best network</h2>\n<img class=\"curve\" alt=\"the best genome's network\" src=\"{}\">\n",
            data_url(&network, "image/png")?
        );
    }
    if !evals.is_empty() {
        let _ = write!(
            w,
            "<h2>Evaluation</h2>\n<table class=\"grid\"><tr><th>policy</th><th>episodes</th><th>mean return</th><th>std</th><th>mean length</th><th>ran to the limit</th>"
        );
        if let Some(k) = metric {
            let _ = write!(w, "<th>mean {}</th>", esc(k));
        }
        w.push_str("</tr>");
        for e in evals {
            let _ = write!(
                w,
                "<tr><td>{}</td><td>{}</td><td>{:.2}</td><td>{:.2}</td><td>{:.1}</td><td>{:.0} %</td>",
                e.policy,
                e.episodes,
                e.mean_return,
                e.std_return,
                e.mean_length,
                100.0 * e.full_length_rate
            );
            if metric.is_some() {
                let _ = write!(w, "<td>{:.2}</td>", e.mean_metric.unwrap_or(f64::NAN));
            }
            w.push_str("</tr>");
        }
        w.push_str("</table>\n");
    }
    let gif = run.path.join("episode.gif");
    if gif.exists() {
        let _ = write!(
            w,
            "<h2>An evaluation episode</h2>\n<img class=\"gif\" alt=\"evaluation episode\" src=\"{}\">\n",
            data_url(&gif, "image/gif")?
        );
    }
    let _ = write!(w, "<h2>Last metrics</h2>\n<table class=\"grid\">");
    for c in m.columns.iter().filter(|c| c.as_str() != TIME_KEY) {
        if let Some(v) = last(c) {
            let _ = write!(w, "<tr><th>{}</th><td>{}</td></tr>", esc(c), esc(&format!("{v:.6}")));
        }
    }
    w.push_str("</table>\n");
    let config = cfg.to_toml()?;
    let _ = write!(w, "<h2>Config</h2>\n<pre>{}</pre>\n</body></html>\n", esc(&config));

    let path = run.path.join("report.html");
    crate::learn::run::checkpoint::write_atomic(&path, h.as_bytes())?;
    Ok(path)
}

const STYLE: &str = "body{font-family:system-ui,sans-serif;max-width:960px;margin:2em auto;padding:0 1em;color:#222}\
h1{font-size:1.6em;margin-bottom:0}.dir{color:#666;margin-top:.2em;font-family:monospace}\
h2{font-size:1.2em;border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.6em}\
table{border-collapse:collapse}th,td{padding:.25em .8em;text-align:left}\
table.grid td,table.grid th{border:1px solid #ddd}td{font-variant-numeric:tabular-nums}\
img.curve{width:100%}img.gif{image-rendering:pixelated;width:256px}\
pre{background:#f6f6f6;padding:1em;overflow-x:auto}";

fn data_url(path: &std::path::Path, mime: &str) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Ok(format!("data:{mime};base64,{}", base64::engine::general_purpose::STANDARD.encode(bytes)))
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}
