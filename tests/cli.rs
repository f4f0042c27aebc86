//! The command line as a user runs it.
#![cfg(feature = "cli")]

mod common;

use std::io::Write;
use std::process::{Command, Stdio};

fn gpugym(args: &[&str], stdin: &str) -> (i32, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_gpugym"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(stdin.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!err.contains("panicked"), "gpugym {args:?} panicked: {err}");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).to_string(), err)
}

fn json(line: &str) -> serde_json::Value {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
}

#[test]
fn envs_lists_every_env_with_its_spaces() {
    let (code, out, _) = gpugym(&["envs", "--json"], "");
    assert_eq!(code, 0);
    let rows: Vec<_> = out.lines().map(json).collect();
    assert_eq!(rows.len(), gpugym::envs::REGISTRY.len());
    let pong = rows.iter().find(|r| r["env"] == "pong").expect("pong is listed");
    assert_eq!((pong["action_space"].as_str(), pong["obs_dim"].as_u64()), (Some("Discrete(3)"), Some(6)));
    let cart = rows.iter().find(|r| r["env"] == "cartpole").unwrap();
    assert_eq!(cart["action_space"], "Discrete(2)");
    assert_eq!(cart["obs_dim"], 4);
    let moon = rows.iter().find(|r| r["env"] == "moon").unwrap();
    assert_eq!(moon["action_space"], "Box(-1.0, 1.0, (3,))");
}

/// The adapter probe of `--backend auto`, run as the installed binary is (no
/// XDG_RUNTIME_DIR, which .cargo/config.toml sets for cargo's own processes), prints no
/// `error:` line: with Mesa's Vulkan driver installed, its display probe used to.
#[test]
fn probing_the_adapters_prints_no_error_line() {
    let out = Command::new(env!("CARGO_BIN_EXE_gpugym"))
        .args(["bench", "--env", "cartpole", "--obs", "state", "--backend", "auto", "--num-envs", "64", "--steps", "2"])
        .args(["--warmup", "1", "--json"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(!err.lines().any(|l| l.contains("error")), "{err}");
}

#[test]
fn bench_json_reports_steps_per_second() {
    let (code, out, err) = gpugym(
        &[
            "bench",
            "--env",
            "cartpole",
            "--obs",
            "state",
            "--backend",
            "cpu",
            "--num-envs",
            "64",
            "--steps",
            "10",
            "--json",
        ],
        "",
    );
    assert_eq!(code, 0, "{err}");
    let r = json(out.trim());
    for k in ["env", "obs", "backend", "num_envs", "steps", "steps_per_sec"] {
        assert!(!r[k].is_null(), "missing {k} in {r}");
    }
    assert_eq!(r["env"], "cartpole");
    assert_eq!(r["num_envs"], 64);
    assert!(r["steps_per_sec"].as_f64().unwrap() > 0.0);
}

#[test]
fn bench_json_reports_pixel_steps_against_both_write_probes() {
    let args = [
        "bench",
        "--env",
        "cartpole",
        "--obs",
        "pixels",
        "--backend",
        "cpu",
        "--num-envs",
        "64",
        "--steps",
        "5",
        "--json",
    ];
    let (code, out, err) = gpugym(&args, "");
    assert_eq!(code, 0, "{err}");
    let r = json(out.trim());
    let rate = r["steps_per_sec"].as_f64().unwrap();
    assert_eq!(r["bytes_written_per_step"], 4096);
    for (gbs, fraction) in
        [("write_bandwidth_gbs", "fraction_of_bandwidth"), ("stream_bandwidth_gbs", "fraction_of_stream_bandwidth")]
    {
        let g = r[gbs].as_f64().unwrap_or_else(|| panic!("missing {gbs} in {r}"));
        assert!(g > 0.0, "{gbs} in {r}");
        let f = r[fraction].as_f64().unwrap_or_else(|| panic!("missing {fraction} in {r}"));
        assert!((f - rate * 4096.0 / (g * 1e9)).abs() <= 1e-9 * f.max(1.0), "{fraction} in {r}");
    }
}

#[test]
fn step_oracle_answers_each_line() {
    // Row 1 of the Gymnasium fixture, then a field left out, then the quadcopter equations.
    let input = "{\"state\": {\"x\": 1.5126774311065674, \"x_dot\": -2.956676483154297, \"theta\": -0.09103383123874664, \"theta_dot\": 2.492617607116699}, \"action\": 0}\n\
                 {\"state\": {\"x\": 0.0, \"x_dot\": 0.0, \"theta\": 0.0}, \"action\": 1, \"t\": 499}\n";
    let (code, out, err) = gpugym(&["step", "--env", "cartpole"], input);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<_> = out.lines().map(json).collect();
    assert_eq!(lines.len(), 2);
    let want = [1.4535439014434814, -3.1509337425231934, -0.04118147864937782, 2.7560698986053467];
    for (j, k) in ["x", "x_dot", "theta", "theta_dot"].iter().enumerate() {
        let got = lines[0]["state"][k].as_f64().unwrap();
        assert!((got - want[j]).abs() <= 1e-5 * want[j].abs() + 1e-7, "{k}: {got} vs {}", want[j]);
    }
    assert_eq!(lines[0]["terminated"], false);
    assert_eq!(lines[0]["reward"], 1.0);
    assert_eq!(lines[1]["truncated"], true, "t = 499 then one more step reaches the 500 limit");
    assert_eq!(lines[1]["obs"].as_array().unwrap().len(), 4);

    let (code, out, _) =
        gpugym(&["step", "--env", "quadcopter"], "{\"state\": {\"y\": 300, \"vy\": 0}, \"action\": 1}\n");
    assert_eq!(code, 0);
    let l = json(out.trim());
    assert!((l["state"]["y"].as_f64().unwrap() - 300.202).abs() < 1e-4);
}

#[test]
fn bad_input_exits_with_a_message_not_a_panic() {
    let (code, _, err) = gpugym(&["step", "--env", "cartpole"], "{\"state\": {\"angle\": 1}, \"action\": 0}\n");
    assert_eq!(code, 2);
    assert!(err.contains("line 1") && err.contains("angle"), "{err}");
    let (code, _, err) = gpugym(&["step", "--env", "cartpole"], "{\"state\": {}, \"action\": \"NaN\"}\n");
    assert_eq!(code, 2);
    assert!(err.contains("NaN"), "{err}");
    let (code, _, err) = gpugym(&["bench", "--env", "cartpole", "--set", "params.tauu=0.1", "--steps", "1"], "");
    assert_eq!(code, 2);
    assert!(err.contains("params.tauu"), "{err}");
    let (code, _, err) = gpugym(&["render", "--env", "nope", "--out", "/tmp/x.png"], "");
    assert_eq!(code, 2);
    assert!(err.contains("nope") && err.contains("cartpole"), "{err}");
}

#[test]
fn render_writes_a_png_strip() {
    let out = std::env::temp_dir().join(format!("gpugym-render-{}.png", std::process::id()));
    let (code, _, err) = gpugym(
        &["render", "--env", "dino", "--seed", "3", "--steps", "4", "--scale", "2", "--out", out.to_str().unwrap()],
        "",
    );
    assert_eq!(code, 0, "{err}");
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((w, h), (5 * 130 - 2, 128));
    std::fs::remove_file(out).ok();
}

#[test]
fn gpu_step_oracle_agrees_with_the_cpu_oracle() {
    // Needs an adapter (lavapipe in CI).
    if common::gpu_context().is_none() {
        return;
    }
    let input = "{\"state\": {\"x\": 100.0, \"y\": 200.0, \"vx\": 1.0, \"angle\": 30.0, \"moon_x\": 400.0, \"moon_y\": 300.0}, \"action\": [0.9, 0.0, 0.8], \"t\": 7, \"seed\": 3, \"env_index\": 12}\n\
                 {\"state\": {\"x\": 390.0, \"y\": 300.0, \"moon_x\": 400.0, \"moon_y\": 300.0}, \"action\": [0.0, 0.0, 0.0], \"seed\": 3, \"episode\": 2}\n";
    let (c1, cpu, e1) = gpugym(&["step", "--env", "moon", "--backend", "cpu"], input);
    let (c2, gpu, e2) = gpugym(&["step", "--env", "moon", "--backend", "gpu"], input);
    assert_eq!((c1, c2), (0, 0), "{e1} {e2}");
    for (c, g) in cpu.lines().map(json).zip(gpu.lines().map(json)) {
        assert_eq!(c["terminated"], g["terminated"]);
        assert_eq!(c["state"]["hits"], g["state"]["hits"]);
        for (k, v) in c["state"].as_object().unwrap() {
            let (a, b) = (v.as_f64().unwrap(), g["state"][k].as_f64().unwrap());
            assert!((a - b).abs() <= 1e-5 * a.abs() + 1e-6, "{k}: cpu {a} gpu {b}");
        }
    }
    // The second line touches the moon: it respawns from the RNG, identically on both sides.
    assert_eq!(json(cpu.lines().nth(1).unwrap())["state"]["hits"], 1);
}

#[test]
fn train_writes_a_run_directory_and_eval_reads_it() {
    let dir = std::env::temp_dir().join(format!("gpugym-cli-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let (code, out, err) = gpugym(
        &[
            "train",
            "--config",
            "configs/ppo_cartpole.toml",
            "--backend",
            "cpu",
            "--out",
            d,
            "--set",
            "ppo.total_timesteps=2048",
            "--set",
            "run.eval_episodes=5",
        ],
        "",
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("run directory") && out.contains("evaluation: 5 episodes"), "{out}");
    // stderr is a pipe here, not a terminal: plain progress lines instead of the bar, the
    // first update's and the last one's.
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("progress: ")).collect();
    assert_eq!(lines.len(), 2, "{err}");
    assert!(lines[0].contains("step 1024/2048 (50%)") && lines[0].contains("steps/s return"), "{err}");
    assert!(lines[1].contains("step 2048/2048 (100%)") && lines[1].contains("eta 0:00"), "{err}");
    // The resolved config is written in each table's field order, numbers as given.
    let text = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(text.starts_with("[env]\nenv = \"cartpole\""), "{text}");
    assert!(text.contains("[ppo]\ntotal_timesteps = 2048\n") && text.contains("clip_coef = 0.2\n"), "{text}");
    let out_train = out.clone();
    assert!(out.contains("gif:"), "{out}");
    for f in ["config.toml", "metrics.csv", "checkpoint.bin", "eval.json", "curve.png", "episode.gif"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    // The resolved config holds the override.
    assert!(std::fs::read_to_string(dir.join("config.toml")).unwrap().contains("total_timesteps = 2048"));
    // report.html: one page with everything inside it (the curve and the GIF as data URLs,
    // both evaluations, the config), nothing fetched from elsewhere.
    let page = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(out.contains("report.html"), "{out}");
    for want in [
        "data:image/png;base64,",
        "data:image/gif;base64,",
        "<td>deterministic</td><td>5</td>",
        "<td>sampled</td>",
        "total_timesteps = 2048",
        "wall time",
    ] {
        assert!(page.contains(want), "report.html lacks {want}");
    }
    assert!(!page.contains("src=\"http") && !page.contains("href=") && !page.contains("<script"), "self-contained");
    tensorboard_reads_the_event_files(&dir);
    let (code, out, err) = gpugym(&["eval", "--run", d, "--episodes", "7", "--json", "--backend", "cpu"], "");
    assert_eq!(code, 0, "{err}");
    let r = json(out.trim());
    for k in ["episodes", "mean_return", "std_return", "mean_length"] {
        assert!(!r[k].is_null(), "missing {k} in {r}");
    }
    assert_eq!(r["episodes"], 7);
    assert_eq!(r["policy"], "deterministic");
    // The sampled policy: seeded, so the same run evaluates the same way twice.
    assert!(out_train.contains("deterministic policy") && out_train.contains("sampled policy"), "{out_train}");
    let sampled = || {
        let (code, out, err) = gpugym(&["eval", "--run", d, "--episodes", "7", "--json", "--sample"], "");
        assert_eq!(code, 0, "{err}");
        json(out.trim())
    };
    let (s1, s2) = (sampled(), sampled());
    assert_eq!(s1["policy"], "sampled");
    assert_eq!(s1["mean_return"], s2["mean_return"]);
    // An animated GIF of an episode, from the env's 64x64 frames.
    let gif = dir.join("episode.gif");
    let (code, _, err) =
        gpugym(&["eval", "--run", d, "--episodes", "1", "--backend", "cpu", "--gif", gif.to_str().unwrap()], "");
    assert_eq!(code, 0, "{err}");
    let bytes = std::fs::read(&gif).unwrap();
    assert_eq!(&bytes[..6], b"GIF89a");
    assert_eq!(u16::from_le_bytes([bytes[6], bytes[7]]), 256, "64 px scaled by 4");
    assert!(err.contains("frames"), "{err}");
    let frames =
        |e: &str| -> usize { e.split("wrote ").nth(1).and_then(|r| r.split(' ').next()).unwrap().parse().unwrap() };
    let one = frames(&err);
    let (code, _, err) = gpugym(
        &[
            "eval",
            "--run",
            d,
            "--episodes",
            "1",
            "--backend",
            "cpu",
            "--gif",
            gif.to_str().unwrap(),
            "--gif-episodes",
            "2",
        ],
        "",
    );
    assert_eq!(code, 0, "{err}");
    assert!(frames(&err) > one, "two episodes make a longer GIF than one: {err}");
    // Resume continues to the (already reached) budget without error; a bad key is named.
    let (code, _, err) = gpugym(&["train", "--resume", d, "--quiet", "--backend", "cpu"], "");
    assert_eq!(code, 0, "{err}");
    // --set is not silently dropped on resume: the run keeps its config, and says so.
    let (code, _, err) = gpugym(&["train", "--resume", d, "--set", "ppo.total_timesteps=9", "--backend", "cpu"], "");
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--set ppo.total_timesteps=9") && err.contains("config.toml"), "{err}");
    let (code, _, err) =
        gpugym(&["train", "--config", "configs/ppo_cartpole.toml", "--set", "ppo.lr=1", "--out", d], "");
    assert_eq!(code, 2);
    assert!(err.contains("lr"), "{err}");
    // A fresh run into a directory that holds one is refused, and the old run is untouched.
    let metrics = std::fs::read(dir.join("metrics.csv")).unwrap();
    let (code, _, err) =
        gpugym(&["train", "--config", "configs/ppo_cartpole.toml", "--quiet", "--backend", "cpu", "--out", d], "");
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("already holds a run") && err.contains("--resume"), "{err}");
    assert_eq!(std::fs::read(dir.join("metrics.csv")).unwrap(), metrics);
    std::fs::remove_dir_all(&dir).ok();
}

/// TensorBoard's own event reader (its `EventAccumulator`) finds every metrics.csv column with
/// the same steps and values (as f32). Needs a Python with `tensorboard`: `GPUGYM_PYTHON`
/// names it (scripts/test.sh makes one in target/test-python), else `python3`; without it the check says
/// SKIPPED, unless GPUGYM_PYTHON is set, which makes that a failure.
fn tensorboard_reads_the_event_files(dir: &std::path::Path) {
    let required = std::env::var("GPUGYM_PYTHON").ok();
    let python = required.clone().unwrap_or_else(|| "python3".into());
    let script = "import json, sys\n\
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator\n\
ea = EventAccumulator(sys.argv[1]); ea.Reload()\n\
print(json.dumps({t: [[e.step, e.value] for e in ea.Scalars(t)] for t in ea.Tags()['scalars']}))\n";
    let out = Command::new(&python).args(["-c", script, dir.to_str().unwrap()]).output();
    let out = match out {
        Ok(o) if o.status.success() => o,
        other => {
            let why = match other {
                Ok(o) => String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("").to_string(),
                Err(e) => e.to_string(),
            };
            assert!(required.is_none(), "GPUGYM_PYTHON={python} cannot read the event files: {why}");
            eprintln!("SKIPPED: TensorBoard's reader ({python}: {why})");
            return;
        }
    };
    let tb: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let mut checked = 0;
    for (c, key) in header.iter().enumerate().skip(2) {
        let want: Vec<(u64, f32)> = rows
            .iter()
            .filter_map(|r| {
                r[c].parse::<f64>().ok().filter(|v| v.is_finite()).map(|v| (r[0].parse().unwrap(), v as f32))
            })
            .collect();
        let got: Vec<(u64, f32)> = tb[*key]
            .as_array()
            .map(|a| a.iter().map(|p| (p[0].as_u64().unwrap(), p[1].as_f64().unwrap() as f32)).collect())
            .unwrap_or_default();
        assert_eq!(got, want, "TensorBoard's {key}");
        checked += want.len();
    }
    assert!(checked > 20 && tb["charts/episodic_return"].as_array().is_some_and(|a| a.len() == 2), "{tb}");
}

#[test]
fn ctrl_c_stops_training_with_a_checkpoint_that_resume_continues() {
    let dir = std::env::temp_dir().join(format!("gpugym-cli-sigint-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_gpugym"))
        .args(["train", "--config", "configs/ppo_cartpole.toml", "--backend", "cpu", "--quiet", "--out", d])
        .args(["--set", "ppo.total_timesteps=50000000", "--set", "run.checkpoint_every=100000"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for the first logged update, then interrupt as a terminal's Ctrl-C would.
    let metrics = dir.join("metrics.csv");
    let t0 = std::time::Instant::now();
    while !metrics.exists() && t0.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(metrics.exists(), "training never logged an update");
    assert!(!dir.join("checkpoint.bin").exists(), "no periodic checkpoint yet (checkpoint_every is huge)");
    let ok = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(ok.success());
    let out = child.wait_with_output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(130), "{stdout}{stderr}");
    assert!(stdout.contains("continue with: gpugym train --resume"), "{stdout}");
    assert!(dir.join("checkpoint.bin").exists(), "the interrupt wrote a checkpoint");
    // The checkpoint is complete: the run reopens from it.
    let (code, out, err) = gpugym(&["eval", "--run", d, "--episodes", "2", "--json", "--backend", "cpu"], "");
    assert_eq!(code, 0, "{err}");
    assert_eq!(json(out.trim())["episodes"], 2);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn same_seed_same_training_other_seed_other_training() {
    // Separate processes: burn's CPU backend keeps process-wide state (its RNG, thread pool)
    // that other tests of one test binary would share.
    let run = |seed: &str, tag: &str| -> Vec<String> {
        let dir = std::env::temp_dir().join(format!("gpugym-cli-det-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let d = dir.to_str().unwrap();
        let seed = format!("run.seed={seed}");
        let args =
            ["train", "--config", "configs/ppo_cartpole.toml", "--backend", "cpu", "--learner", "cpu", "--quiet"];
        let (code, _, err) = gpugym(
            &[
                &args[..],
                &["--out", d, "--set", "ppo.total_timesteps=3072", "--set", &seed, "--set", "run.eval_episodes=3"],
            ]
            .concat(),
            "",
        );
        assert_eq!(code, 0, "{err}");
        let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        // Every column but the two wall-clock ones.
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let timing: Vec<usize> =
            ["charts/SPS", "time/time_elapsed"].iter().map(|k| header.iter().position(|h| h == k).unwrap()).collect();
        csv.lines()
            .skip(1)
            .map(|l| {
                let cells = l.split(',').enumerate().filter(|(i, _)| !timing.contains(i));
                cells.map(|(_, v)| v).collect::<Vec<_>>().join(",")
            })
            .collect()
    };
    let a = run("5", "a");
    assert_eq!(a.len(), 3, "three updates logged");
    assert_eq!(a, run("5", "b"), "same seed, same metrics");
    assert_ne!(a, run("6", "c"), "another seed, other metrics");
}

#[test]
fn bad_input_is_refused_with_a_message_that_names_it() {
    // A batch that cannot fit in memory is refused before anything is allocated, with the
    // bytes it needs and the memory available (it used to allocate until the OOM killer).
    for obs in ["pixels", "state"] {
        let args = ["bench", "--env", "pixel_lander", "--obs", obs, "--backend", "cpu", "--num-envs", "100000000000"];
        let (code, _, err) = gpugym(&args, "");
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("num_envs") && err.contains("GiB of host memory") && err.contains("available"), "{err}");
    }
    // A missing file is named once, with the OS's reason once.
    let (code, _, err) = gpugym(&["train", "--config", "configs/no_such.toml"], "");
    assert_eq!(code, 2);
    assert!(err.contains("configs/no_such.toml"), "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    let (code, _, err) = gpugym(&["eval", "--run", "runs/no-such-run"], "");
    assert_eq!(code, 2);
    assert!(err.contains("runs/no-such-run") && err.contains("no such run directory"), "{err}");
}

#[test]
fn plot_overlays_runs_and_groups_seeds_of_one_config() {
    let base = std::env::temp_dir().join(format!("gpugym-cli-plot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let dirs: Vec<String> = ["s1", "s2", "lr"].iter().map(|t| base.join(t).to_str().unwrap().to_string()).collect();
    for (d, sets) in dirs.iter().zip([
        ["run.seed=1", "ppo.learning_rate=1e-3"],
        ["run.seed=2", "ppo.learning_rate=1e-3"],
        ["run.seed=1", "ppo.learning_rate=3e-4"],
    ]) {
        let args = ["train", "--config", "configs/ppo_cartpole.toml", "--backend", "cpu", "--quiet", "--out", d];
        let more =
            ["--set", "ppo.total_timesteps=4096", "--set", "run.eval_episodes=2", "--set", sets[0], "--set", sets[1]];
        let (code, _, err) = gpugym(&[&args[..], &more[..]].concat(), "");
        assert_eq!(code, 0, "{err}");
        // Each run's own curve: an RGB PNG, two panels' worth of height.
        let png = std::fs::read(std::path::Path::new(d).join("curve.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 900, "width");
    }
    let out = base.join("cmp.png");
    let o = out.to_str().unwrap();
    let (code, _, err) = gpugym(&["plot", &dirs[0], &dirs[1], &dirs[2], "--out", o], "");
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("3 runs in 2 groups"), "the two seeds of one config are one group: {err}");
    // The title says what the runs share, the legend what differs between the configs.
    assert!(err.contains("title: cartpole · PPO · 3 runs, 2 configs"), "{err}");
    assert!(err.contains("learning_rate=0.001 (2 seeds) | learning_rate=0.0003"), "{err}");
    let (code, _, err) = gpugym(&["plot", &dirs[0], &dirs[2], "--out", o, "--y", "metric"], "");
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("y: episodic metric (none for cartpole);"), "{err}");
    assert_eq!(&std::fs::read(&out).unwrap()[1..4], b"PNG");
    let (code, _, err) = gpugym(&["plot", &dirs[0], "--out", o, "--x", "wall", "--y", "losses/value_loss"], "");
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = gpugym(&["plot", &dirs[0], "--out", o, "--y", "losses/nope"], "");
    assert_eq!(code, 2);
    assert!(err.contains("losses/nope") && err.contains("charts/episodic_return"), "{err}");
    std::fs::remove_dir_all(&base).ok();
}

/// `gpugym neat-config` prints a config that `gpugym train` takes, and a run from it writes
/// the NEAT run directory: the best network's picture and genes beside the checkpoint.
#[test]
fn neat_config_turns_a_neat_python_file_into_a_run() {
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/neat_python_cartpole.cfg");
    let (code, out, err) = gpugym(&["neat-config", file, "--env", "cartpole", "--generations", "3"], "");
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("[neat]") && out.contains("initial_connection = \"partial_direct 0.5\""), "{out}");
    let dir = std::env::temp_dir().join(format!("gpugym-neat-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("neat.toml");
    std::fs::write(&cfg, &out).unwrap();
    let run = dir.join("run");
    let (code, _, err) = gpugym(
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
            "--quiet",
            "--set",
            "run.eval_episodes=2",
        ],
        "",
    );
    assert_eq!(code, 0, "{err}");
    for f in ["network.png", "best_genome.json", "checkpoint.bin", "report.html"] {
        assert!(run.join(f).exists(), "{f} in the run directory");
    }
    let (code, _, err) = gpugym(&["neat-config", file, "--env", "dino"], "");
    assert_ne!(code, 0);
    assert!(err.contains("neat.num_outputs"), "dino has 4 inputs and 3 outputs: {err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn step_oracle_takes_reset_options_and_plays_gymnasiums_episode() {
    // The first recorded Gymnasium episode (dispersion off there): its terrain and first
    // push as reset options, then its actions, one process per step with the state fed back.
    let text = std::fs::read_to_string("tests/fixtures/lunar_lander_gymnasium.jsonl").unwrap();
    let rec = json(text.lines().next().unwrap());
    let options = serde_json::json!({"heights": rec["heights"], "initial_force": rec["force"]});
    let args = ["step", "--env", "lunar_lander", "--set", "params.dispersion=0"];
    let mut state: Option<serde_json::Value> = None;
    for t in 0..3 {
        let mut req = serde_json::json!({"action": rec["actions"][t], "t": t});
        match &state {
            None => req["options"] = options.clone(),
            Some(s) => req["state"] = s.clone(),
        }
        let (code, out, err) = gpugym(&args, &format!("{req}\n"));
        assert_eq!(code, 0, "{err}");
        let answer = json(out.trim());
        let (got, want) = (answer["obs"].as_array().unwrap(), rec["obs"][t + 1].as_array().unwrap());
        assert_eq!(got.len(), 8);
        for (g, w) in got.iter().zip(want) {
            let (g, w) = (g.as_f64().unwrap(), w.as_f64().unwrap());
            assert!((g - w).abs() <= 1e-4, "step {}: {got:?} vs Gymnasium's {want:?}", t + 1);
        }
        state = Some(answer["state"].clone());
    }
    let bad = format!("{}\n", serde_json::json!({"options": {"heights": [1.0, 2.0]}, "action": 0}));
    let (code, _, err) = gpugym(&args, &bad);
    assert_eq!(code, 2);
    assert!(err.contains("options.heights") && err.contains("12"), "{err}");
    let (code, _, err) = gpugym(&["step", "--env", "cartpole"], "{\"options\": {\"x\": 1}, \"action\": 0}\n");
    assert_eq!(code, 2);
    assert!(err.contains("takes no reset options"), "{err}");
}
