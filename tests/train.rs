//! The learner reaches known-good results (release-mode tests, burn's CPU backend), and
//! its run machinery (checkpoints, resume, determinism, config errors) works.
#![cfg(feature = "learn")]

mod common;

use common::learn::{config, device, tmp};

use burn::prelude::*;
use gpugym::learn::config::TrainConfig;
use gpugym::learn::ppo::{Ppo, RolloutMode};
use gpugym::learn::run::RunDir;
use gpugym::learn::{SimBackend, Trainer, evaluate, save_checkpoint, train};

/// `cfg` with its `[ppo.distill]` off (weight 0: no teacher is loaded, no state read), the
/// main job's config as a plain pixel PPO base.
fn no_teacher(mut cfg: TrainConfig) -> TrainConfig {
    if let gpugym::learn::config::AlgoConfig::Ppo(p) = &mut cfg.algo
        && let Some(d) = p.distill.as_mut()
    {
        d.coef = 0.0;
    }
    cfg
}

fn learner(cfg: &TrainConfig, run: &RunDir, device: &Device, sim: &SimBackend, resume: bool) -> gpugym::Result<Ppo> {
    Ppo::open_run(cfg, run, device, sim, resume)
}

/// The deterministic evaluation of a trainer's policy.
fn eval(t: &dyn Trainer, cfg: &TrainConfig, sim: &SimBackend, episodes: usize) -> gpugym::learn::EvalReport {
    evaluate(t.policy().unwrap().as_ref(), cfg, sim, episodes, false).unwrap()
}

/// Train a shipped config to its budget on the CPU; the learner, its config and the 100-episode
/// evaluation. The run directory is removed.
fn train_shipped(name: &str) -> (Ppo, TrainConfig, gpugym::learn::EvalReport) {
    let cfg = config(name, &[]);
    let mut run = RunDir::create(Some(tmp(name.trim_end_matches(".toml"))), &cfg).unwrap();
    let sim = SimBackend::cpu();
    let mut ppo = learner(&cfg, &run, &device(), &sim, false).unwrap();
    train(&mut ppo, &cfg, &mut run, |_| {}).unwrap();
    let report = eval(&ppo, &cfg, &sim, 100);
    std::fs::remove_dir_all(&run.path).ok();
    (ppo, cfg, report)
}

#[test]
fn ppo_solves_cartpole_with_the_shipped_config() {
    let t = std::time::Instant::now();
    let (ppo, _, report) = train_shipped("ppo_cartpole.toml");
    assert!(ppo.global_step <= 500_000);
    eprintln!(
        "cartpole: {} steps in {:.1}s, eval mean return {:.1} +- {:.1}",
        ppo.global_step,
        t.elapsed().as_secs_f64(),
        report.mean_return,
        report.std_return
    );
    assert_eq!(report.episodes, 100);
    assert!(report.mean_return >= 475.0, "mean return {} over 100 episodes", report.mean_return);
}

/// The quadcopter thesis's other two learners on CartPole, each with its shipped config.
#[test]
fn a2c_and_reinforce_solve_cartpole_with_the_shipped_configs() {
    for name in ["a2c_cartpole.toml", "reinforce_cartpole.toml"] {
        let t = std::time::Instant::now();
        let (ppo, _, report) = train_shipped(name);
        eprintln!(
            "{name}: {} steps in {:.1}s, eval mean return {:.1} +- {:.1}",
            ppo.global_step,
            t.elapsed().as_secs_f64(),
            report.mean_return,
            report.std_return
        );
        assert!(ppo.global_step <= 500_000);
        assert_eq!(report.episodes, 100);
        assert!(report.mean_return >= 475.0, "{name}: mean return {} over 100 episodes", report.mean_return);
    }
}

#[test]
fn ppo_beats_the_pong_opponent_from_state_with_the_shipped_config() {
    // A random paddle loses about 21-0; the target: ahead on average over 100 games.
    let (_, _, report) = train_shipped("ppo_pong.toml");
    let score = report.mean_metric.expect("pong reports its score");
    eprintln!(
        "pong (state): mean score {score:.2} over {} games, mean length {:.0}",
        report.episodes, report.mean_length
    );
    assert!(score > 0.0, "mean score {score}");
}

#[test]
fn ppo_drives_a_lap_of_the_racecar_track_with_the_shipped_config() {
    // From the rays: the greedy policy passes all 48 gates of the `train` track (the lap ends
    // the episode); how it does on the unseen `test` track is printed, not held.
    let (ppo, mut cfg, report) = train_shipped("ppo_racecar.toml");
    eprintln!("racecar (train): {}", report.summary());
    assert_eq!(report.mean_metric, Some(48.0), "{}", report.summary());
    cfg.run.eval_set.push("track=test".into());
    eprintln!("racecar (test track): {}", eval(&ppo, &cfg, &SimBackend::cpu(), 16).summary());
}

#[test]
fn ppo_runs_dino_to_the_step_limit_with_the_shipped_config() {
    // The target: >= 90 % of evaluation episodes reach the 10,000-step limit.
    let (_, _, report) = train_shipped("ppo_dino.toml");
    eprintln!("dino: {:.0} % of 100 episodes reach the limit", 100.0 * report.full_length_rate);
    assert!(report.full_length_rate >= 0.9, "only {:.0} % reach the limit", 100.0 * report.full_length_rate);
}

#[test]
fn ppo_hovers_the_quadcopter_better_than_the_thesis() {
    // The thesis's task: start at 300, its reward; its best result was about -3.
    let (ppo, cfg, report) = train_shipped("ppo_quadcopter.toml");
    eprintln!("quadcopter from 300: mean return {:.2} over {} episodes", report.mean_return, report.episodes);
    assert!(report.mean_return >= -3.0, "mean return {}", report.mean_return);
    assert_eq!(report.full_length_rate, 1.0, "no crash");
    // From starts spread over [200, 400]: reach 300 and hold |y - 300| < 5 over the second half.
    let mut spread = cfg.clone();
    spread.env.set("params.start_spread=100").unwrap();
    spread.env.set("params.crash_penalty=0").unwrap();
    let (mut env, _) = gpugym::sim::make(&spread.env, 100, 99, gpugym::Backend::Cpu, None).unwrap();
    let policy = ppo.model.valid();
    let mut worst_late: f32 = 0.0;
    for t in 0..499 {
        let obs = env.obs().to_vec();
        let x = Tensor::<2>::from_data(TensorData::new(obs, [100, 2]), &ppo.device);
        let logits = policy.policy(x).into_data().try_to_vec::<f32>().unwrap();
        let a: Vec<f32> = logits.chunks(2).map(|l| if l[1] > l[0] { 1.0 } else { 0.0 }).collect();
        env.step(&a).unwrap();
        assert!(env.terminated().iter().all(|&x| x == 0), "crashed at step {t}");
        if t >= 250 {
            worst_late = env.obs().chunks(2).fold(worst_late, |w, o| w.max(o[0].abs() * 300.0));
        }
    }
    eprintln!("quadcopter from spread starts: worst |y - 300| over steps 250..500 = {worst_late:.2}");
    assert!(worst_late < 5.0, "{worst_late}");
}

/// Both update paths: burn's optimiser (`ppo.fused = false`) and the fused one's flat Adam.
#[test]
fn checkpoints_restore_weights_optimizer_and_counters() {
    for fused in [false, true] {
        checkpoints_restore("ppo", fused);
    }
}

/// A2C (RMSprop, flat and burn's) and REINFORCE on PPO's learner resume the same way.
#[test]
fn a2c_and_reinforce_checkpoints_restore_weights_optimizer_and_counters() {
    for table in ["a2c", "reinforce"] {
        for fused in [false, true] {
            checkpoints_restore(table, fused);
        }
    }
}

fn checkpoints_restore(table: &str, fused: bool) {
    let budget = if table == "reinforce" { 20_000 } else { 4096 };
    let sets = |fused: bool| {
        [
            format!("{table}.total_timesteps={budget}"),
            "run.checkpoint_every=1".to_string(),
            format!("{table}.fused={fused}"),
        ]
    };
    let name = format!("{table}_cartpole.toml");
    let s = sets(fused);
    let cfg = config(&name, &s.iter().map(String::as_str).collect::<Vec<_>>());
    let optimizer = cfg.algo.on_policy().unwrap().optimizer;
    let mut run = RunDir::create(Some(tmp(&format!("resume-{table}-{fused}"))), &cfg).unwrap();
    let sim = SimBackend::cpu();
    let mut a = learner(&cfg, &run, &device(), &sim, false).unwrap();
    for _ in 0..3 {
        let m = a.iterate().unwrap();
        run.log(&m).unwrap();
    }
    save_checkpoint(&a, &cfg, &run).unwrap();
    assert!(!run.checkpoint_path().with_extension("tmp").exists(), "the temp file is renamed away");
    let b = learner(&cfg, &run, &device(), &sim, true).unwrap();
    assert_eq!((b.update, b.global_step), (a.update, a.global_step));
    let probe = Tensor::<2>::from_data(TensorData::new(vec![0.1f32, -0.2, 0.03, 0.4], [1, 4]), &a.device);
    let (pa, pb) = (a.model.policy(probe.clone()).into_data(), b.model.policy(probe.clone()).into_data());
    assert_eq!(pa, pb, "weights restored");
    assert_eq!(a.fused.is_some(), fused, "ppo.fused = {fused} picks the update path");
    if let (Some(fa), Some(fb)) = (&a.fused, &b.fused) {
        // The flat optimiser's state came back, and the flat copy is the model.
        assert_eq!(fa.flat_optim, fb.flat_optim, "the fused update's optimiser state restored");
        assert_eq!(fa.params, fb.params, "the flat parameters are the restored model's");
        assert_ne!(fa.flat_optim, optimizer.flat(fa.params.len()), "it had taken steps");
        // A checkpoint of one path does not resume on the other: the error says which to use.
        let s = sets(false);
        let other = config(&name, &s.iter().map(String::as_str).collect::<Vec<_>>());
        let e = learner(&other, &run, &device(), &sim, true).err().expect("the other path is refused").to_string();
        let part = if table == "a2c" { "`rmsprop`" } else { "`adam`" };
        assert!(e.contains(part) && e.contains(&format!("--set {table}.fused=true")), "{e}");
        std::fs::remove_dir_all(&run.path).ok();
        return;
    }
    // The optimizer's state (Adam moments, step count) came back too: the same gradient
    // moves both models to the same place (a fresh Adam would take a different first step).
    let step = |p: &mut Ppo| {
        let x = Tensor::<2>::from_data(TensorData::new(vec![0.3f32, 0.1, -0.2, 0.5], [1, 4]), &p.device);
        let loss = p.model.policy(x.clone()).sum() + p.model.value(x).sum();
        let grads = burn::optim::GradientsParams::from_grads(loss.backward(), &p.model);
        p.model = p.optim.step(1e-3, p.model.clone(), grads);
        p.model.policy(probe.clone()).into_data().try_to_vec::<f32>().unwrap()
    };
    let (mut a, mut b) = (a, b);
    let (after_a, after_b) = (step(&mut a), step(&mut b));
    assert_eq!(after_a, after_b, "optimizer state restored");
    let mut fresh = learner(&cfg, &run, &device(), &sim, true).unwrap();
    fresh.optim = optimizer.burn();
    assert_ne!(step(&mut fresh), after_a, "the check can tell a fresh optimizer apart");
    let mut b2 = b;
    // Finishing the resumed run reaches the configured budget and appends metrics.
    let mut run2 = RunDir::open(&run.path).unwrap().0;
    train(&mut b2, &cfg, &mut run2, |_| {}).unwrap();
    let updates = cfg.algo.on_policy().unwrap().num_updates();
    assert_eq!(b2.update, updates);
    let csv = std::fs::read_to_string(run.path.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + updates, "header + one row per update");
    let header = csv.lines().next().unwrap();
    assert!(header.contains("charts/episodic_return,") && header.contains("losses/entropy"), "{header}");
    assert_eq!(header.contains("losses/approx_kl"), table == "ppo", "PPO's KL column, only PPO's: {header}");
    // A damaged checkpoint is an error naming the file, not a panic.
    let path = run.checkpoint_path();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let e = learner(&cfg, &run, &device(), &sim, true).err().expect("a truncated checkpoint is refused");
    assert!(e.to_string().contains("checkpoint.bin"), "{e}");
    // One flipped byte in the middle (the weights) is caught by the checksum.
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 2] ^= 0x01;
    std::fs::write(&path, &flipped).unwrap();
    let e = learner(&cfg, &run, &device(), &sim, true).err().expect("a damaged checkpoint is refused").to_string();
    assert!(e.contains("checkpoint.bin") && e.contains("checksum"), "{e}");
    // Another algorithm's checkpoint is refused, naming both.
    let mut ck = gpugym::learn::run::checkpoint::Checkpoint::from_bytes(&bytes, &path).unwrap();
    assert_eq!(
        (ck.algorithm.as_str(), ck.config.contains(&format!("[{table}]"))),
        (table, true),
        "it records what wrote it"
    );
    ck.algorithm = "sac".into();
    ck.write(&path).unwrap();
    let e = learner(&cfg, &run, &device(), &sim, true).err().expect("a foreign checkpoint is refused").to_string();
    assert!(e.contains("`sac`") && e.contains(&format!("`{table}`")), "{e}");
    std::fs::remove_dir_all(&run.path).ok();
}

#[test]
fn train_config_errors_name_the_key() {
    let msg = |sets: &[&str]| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/ppo_cartpole.toml");
        TrainConfig::load(&path, &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>())
            .expect_err("an error")
            .to_string()
    };
    assert!(msg(&["ppo.learning_rat=1e-3"]).contains("learning_rat"));
    assert!(msg(&["ppo.num_minibatches=3"]).contains("num_minibatches"));
    assert!(msg(&["ppo.learning_rate=-1"]).contains("learning_rate"));
    assert!(msg(&["algo.x=1"]).contains("algo"));
    assert!(msg(&["env.env=\"nope\""]).contains("nope"));
    assert!(msg(&["run.eval_episodes=0"]).contains("eval_episodes"));
    assert!(msg(&["ppo.cnn=\"resnet\""]).contains("resnet"));
    assert!(msg(&["ppo.aux_reward_coef=-1"]).contains("aux_reward_coef"));
    assert!(msg(&["ppo.aux_state_coef=-1"]).contains("aux_state_coef"));
    // The privileged state head reads a CNN's features: refused on a state env.
    let cfg = config("ppo_cartpole.toml", &["ppo.aux_state_coef=1"]);
    let run = RunDir::create(Some(tmp("aux-state-head")), &cfg).unwrap();
    let e = learner(&cfg, &run, &device(), &SimBackend::cpu(), false).err().expect("refused").to_string();
    assert!(e.contains("aux_state_coef") && e.contains("pixel"), "{e}");
    std::fs::remove_dir_all(&run.path).ok();
    // The auxiliary head needs a CNN torso: refused on a state env when the learner is built.
    let cfg = config("ppo_cartpole.toml", &["ppo.aux_reward_coef=0.5"]);
    let run = RunDir::create(Some(tmp("aux-state")), &cfg).unwrap();
    let e = learner(&cfg, &run, &device(), &SimBackend::cpu(), false).err().expect("refused").to_string();
    assert!(e.contains("aux_reward_coef") && e.contains("pixel"), "{e}");
    std::fs::remove_dir_all(&run.path).ok();
    // The random shift moves pixel stacks: bounded, and refused on a state env.
    let e = msg(&["ppo.random_shift=17"]);
    assert!(e.contains("ppo.random_shift") && e.contains("0..=16"), "{e}");
    let cfg = config("ppo_cartpole.toml", &["ppo.random_shift=4"]);
    let run = RunDir::create(Some(tmp("shift-state")), &cfg).unwrap();
    let e = learner(&cfg, &run, &device(), &SimBackend::cpu(), false).err().expect("refused").to_string();
    assert!(e.contains("ppo.random_shift") && e.contains("states"), "{e}");
    std::fs::remove_dir_all(&run.path).ok();
    // A rollout that cannot fit in memory is refused before it is allocated, with its size.
    let cfg = config(
        "ppo_pixel_lander.toml",
        &["ppo.num_steps=10000000", "ppo.num_minibatches=1", "ppo.total_timesteps=160000000"],
    );
    let run = RunDir::create(Some(tmp("huge-rollout")), &cfg).unwrap();
    let e = learner(&cfg, &run, &device(), &SimBackend::cpu(), false).err().expect("refused").to_string();
    assert!(e.contains("ppo.num_steps") && e.contains("GiB of host memory"), "{e}");
    std::fs::remove_dir_all(&run.path).ok();
    // GPU-only overrides apply once, into the resolved config, and name a bad key.
    let mut cfg = config("ppo_cartpole.toml", &["run.gpu_set=[\"ppo.num_envs=64\", \"run.seed=9\"]"]);
    assert_eq!(cfg.algo.num_envs(), 8);
    cfg.apply_gpu_set().unwrap();
    assert_eq!((cfg.algo.num_envs(), cfg.run.seed, cfg.run.gpu_set.len()), (64, 9, 0));
    let mut cfg = config("ppo_cartpole.toml", &["run.gpu_set=[\"ppo.num_env=64\"]"]);
    let e = cfg.apply_gpu_set().expect_err("unknown key").to_string();
    assert!(e.contains("gpu_set") && e.contains("num_env"), "{e}");
    // The device loop needs a GPU pixel batch and the wgpu learner: asking a CPU one fails.
    let cfg = config("ppo_cartpole.toml", &[]);
    let run = RunDir::create(Some(tmp("device-actions-cpu")), &cfg).unwrap();
    let mut ppo = learner(&cfg, &run, &device(), &SimBackend::cpu(), false).unwrap();
    assert_eq!(ppo.mode(), RolloutMode::Host);
    for mode in [RolloutMode::Device, RolloutMode::DeviceObservations] {
        let e = ppo.set_mode(mode).expect_err("no device loop on the CPU").to_string();
        assert!(e.contains("rollout mode") && e.contains("GPU batch"), "{e}");
    }
    ppo.set_mode(RolloutMode::Host).unwrap();
    // REINFORCE needs whole episodes in every rollout; A2C's and REINFORCE's keys are their own.
    let cfg = config("reinforce_cartpole.toml", &["reinforce.num_steps=499"]);
    let run2 = RunDir::create(Some(tmp("reinforce-short-rollout")), &cfg).unwrap();
    let e = learner(&cfg, &run2, &device(), &SimBackend::cpu(), false).err().expect("refused").to_string();
    assert!(e.contains("reinforce.num_steps") && e.contains("max_episode_steps (500)"), "{e}");
    std::fs::remove_dir_all(&run2.path).ok();
    let load = |name: &str, set: &str| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(name);
        TrainConfig::load(&path, &[set.to_string()]).expect_err("an error").to_string()
    };
    assert!(load("a2c_cartpole.toml", "a2c.num_steps=5").contains("num_steps"), "SB3's name is n_steps");
    assert!(load("a2c_cartpole.toml", "a2c.rms_prop_eps=0").contains("a2c.rms_prop_eps"));
    assert!(load("reinforce_cartpole.toml", "reinforce.gamma=0").contains("reinforce.gamma"));
    assert!(load("reinforce_cartpole.toml", "reinforce.clip_coef=0.2").contains("clip_coef"));
    // Two algorithm tables, or none, are refused.
    assert!(msg(&["sac.x=1"]).contains("sac"));
    let e = TrainConfig::from_toml("[env]\nenv = \"cartpole\"\n", &[]).unwrap_err().to_string();
    assert!(e.contains("no algorithm table") && e.contains("[ppo]"), "{e}");
    std::fs::remove_dir_all(&run.path).ok();
}

/// A2C and REINFORCE take PPO's policies: a Nature-CNN on pixel stacks (burn's ops, RMSprop
/// for A2C, a baseline for REINFORCE) and a Gaussian on continuous controls (fused). A few
/// updates each: every parameter group moves, the losses are finite, the run resumes.
#[test]
fn a2c_and_reinforce_train_cnn_and_gaussian_policies() {
    let cases = [
        (
            "a2c",
            "pixel_lander",
            "obs = \"pixels\"\n[env.params]\naction_mode = \"discrete\"\nmax_episode_steps = 5",
            "n_steps = 4",
        ),
        (
            "reinforce",
            "pixel_lander",
            "obs = \"pixels\"\n[env.params]\naction_mode = \"discrete\"\nmax_episode_steps = 5",
            "num_steps = 5\nbaseline = true",
        ),
        ("a2c", "moon", "[env.params]\naction_mode = \"continuous\"", "n_steps = 5"),
        ("reinforce", "moon", "[env.params]\naction_mode = \"continuous\"\nmax_episode_steps = 20", "num_steps = 20"),
    ];
    for (table, env, env_extra, algo_extra) in cases {
        let text = format!(
            "[env]\nenv = \"{env}\"\n{env_extra}\n[{table}]\nnum_envs = 2\ntotal_timesteps = 200\nhidden = [16]\n{algo_extra}\n[run]\neval_episodes = 2\n"
        );
        let cfg = TrainConfig::from_toml(&text, &[]).unwrap_or_else(|e| panic!("{table} on {env}: {e}"));
        let mut run = RunDir::create(Some(tmp(&format!("onpolicy-{table}-{env}"))), &cfg).unwrap();
        let sim = SimBackend::cpu();
        let mut ppo = learner(&cfg, &run, &device(), &sim, false).unwrap();
        let pixels = env == "pixel_lander";
        assert_eq!(ppo.model.cnn.is_some(), pixels, "{table} on {env}: a CNN torso for pixels");
        assert_eq!(ppo.model.log_std.is_some(), !pixels, "{table} on {env}: a Gaussian head for the Box");
        assert_eq!(ppo.fused.is_some(), !pixels, "{table} on {env}: fused for state, burn's ops for pixels");
        let before = gpugym::learn::nets::fused::read_params(&ppo.model).unwrap().0;
        train(&mut ppo, &cfg, &mut run, |_| {}).unwrap();
        let after = gpugym::learn::nets::fused::read_params(&ppo.model).unwrap().0;
        let moved = before.iter().zip(&after).filter(|(a, b)| a != b).count();
        assert!(moved > before.len() / 2, "{table} on {env}: {moved} of {} parameters moved", before.len());
        let csv = std::fs::read_to_string(run.path.join("metrics.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let last: Vec<f64> = csv.lines().last().unwrap().split(',').map(|v| v.parse().unwrap()).collect();
        for k in ["losses/policy_loss", "losses/entropy"] {
            let v = last[header.iter().position(|h| *h == k).unwrap_or_else(|| panic!("{table}: a {k} column"))];
            assert!(v.is_finite(), "{table} on {env}: {k} = {v}");
        }
        let has_value = table == "a2c" || pixels;
        assert_eq!(header.contains(&"losses/value_loss"), has_value, "{table} on {env}: {header:?}");
        save_checkpoint(&ppo, &cfg, &run).unwrap();
        let resumed = learner(&cfg, &run, &device(), &sim, true).unwrap();
        assert_eq!((resumed.update, resumed.global_step), (ppo.update, ppo.global_step));
        assert_eq!(gpugym::learn::nets::fused::read_params(&resumed.model).unwrap().0, after, "{table} on {env}");
        assert!(eval(&ppo, &cfg, &sim, 2).mean_return.is_finite());
        std::fs::remove_dir_all(&run.path).ok();
    }
}

#[test]
fn the_pixel_path_trains_a_cnn_policy_end_to_end() {
    // A tiny pixel run per CNN: two instances, eight steps, one update: the torso, pixel
    // rollout storage and final-stack bootstrapping all run (no learning result expected);
    // with reward normalisation and the auxiliary reward head, whose state a resume restores.
    for cnn in ["nature", "fine", "spatial"] {
        let cnn_set = format!("ppo.cnn=\"{cnn}\"");
        // `fine` with a critic torso of its own.
        let share = cnn != "fine";
        let share_set = format!("ppo.share_features_extractor={share}");
        let cfg = config(
            "ppo_pixel_lander.toml",
            &[
                "ppo.num_envs=2",
                "ppo.num_steps=8",
                "ppo.num_minibatches=2",
                "ppo.update_epochs=1",
                "ppo.total_timesteps=16",
                "ppo.norm_reward=true",
                "ppo.aux_reward_coef=0.5",
                "ppo.aux_state_coef=0.5",
                "ppo.anneal_ent=true",
                "env.params.max_episode_steps=5",
                &cnn_set,
                &share_set,
            ],
        );
        let cfg = no_teacher(cfg);
        let mut run = RunDir::create(Some(tmp(&format!("pixels-{cnn}"))), &cfg).unwrap();
        let sim = SimBackend::cpu();
        let mut ppo = learner(&cfg, &run, &device(), &sim, false).unwrap();
        assert!(ppo.model.cnn.as_ref().is_some_and(|c| format!("{:?}", c.arch()).eq_ignore_ascii_case(cnn)));
        assert!(ppo.model.aux.is_some());
        assert_eq!(ppo.model.critic_cnn.is_none(), share);
        train(&mut ppo, &cfg, &mut run, |_| {}).unwrap();
        let csv = std::fs::read_to_string(run.path.join("metrics.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let row: Vec<f64> = csv.lines().nth(1).unwrap().split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(row[0], 16.0, "global step");
        assert!(row.iter().skip(2).filter(|v| v.is_finite()).count() >= 9, "{cnn}: losses are finite: {row:?}");
        let aux = header.iter().position(|h| *h == "losses/aux_reward_loss").expect("an aux loss column");
        assert!(row[aux].is_finite() && row[aux] > 0.0, "{cnn}: aux loss {}", row[aux]);
        let col = |k: &str| header.iter().position(|h| *h == k).unwrap_or_else(|| panic!("a {k} column"));
        let state_loss = row[col("losses/aux_state_loss")];
        assert!(state_loss.is_finite() && state_loss > 0.0, "{cnn}: state loss {state_loss}");
        let ent = row[col("charts/ent_coef")];
        assert!((ent - 0.01).abs() < 1e-6, "{cnn}: the first update's entropy coefficient {ent}");
        assert!(ppo.model.aux_state.is_some());
        assert!(ppo.return_rms.count > 16.0, "{cnn}: the return moments saw every step");
        let report = eval(&ppo, &cfg, &sim, 2);
        assert_eq!((report.episodes, report.mean_length), (2, 5.0));
        save_checkpoint(&ppo, &cfg, &run).unwrap();
        let resumed = learner(&cfg, &run, &device(), &sim, true).unwrap();
        assert_eq!(resumed.return_rms, ppo.return_rms, "{cnn}: the checkpoint keeps the reward moments");
        std::fs::remove_dir_all(&run.path).ok();
    }
}

/// `ppo.random_shift` moves the stacks the update reads and nothing else: from one seed, the
/// first rollout (its values, hence the explained variance) is the same with and without it,
/// and the update's losses and weights differ.
#[test]
fn the_random_shift_changes_the_update_and_not_the_rollout() {
    let run_with = |pad: usize| {
        let sets = [
            "ppo.num_envs=2".to_string(),
            "ppo.num_steps=8".into(),
            "ppo.num_minibatches=2".into(),
            "ppo.update_epochs=1".into(),
            "ppo.total_timesteps=16".into(),
            format!("ppo.random_shift={pad}"),
        ];
        let cfg = no_teacher(config("ppo_pixel_lander.toml", &sets.iter().map(String::as_str).collect::<Vec<_>>()));
        let mut run = RunDir::create(Some(tmp(&format!("shift-{pad}"))), &cfg).unwrap();
        let mut ppo = learner(&cfg, &run, &device(), &SimBackend::cpu(), false).unwrap();
        train(&mut ppo, &cfg, &mut run, |_| {}).unwrap();
        let csv = std::fs::read_to_string(run.path.join("metrics.csv")).unwrap();
        let header: Vec<String> = csv.lines().next().unwrap().split(',').map(String::from).collect();
        let row: Vec<f64> = csv.lines().nth(1).unwrap().split(',').map(|v| v.parse().unwrap()).collect();
        let get = |k: &str| row[header.iter().position(|h| h == k).unwrap_or_else(|| panic!("a {k} column"))];
        let out = (
            get("losses/explained_variance"),
            get("losses/policy_loss"),
            get("losses/aux_state_loss"),
            gpugym::learn::nets::fused::read_params(&ppo.model).unwrap().0,
        );
        std::fs::remove_dir_all(&run.path).ok();
        out
    };
    let (ev0, pg0, st0, w0) = run_with(0);
    let (ev4, pg4, st4, w4) = run_with(4);
    assert!(ev0.is_finite() && ev0 == ev4, "the rollout's values: {ev0} vs {ev4}");
    assert!(pg0.is_finite() && pg4.is_finite() && st0.is_finite() && st4.is_finite());
    assert!(pg0 != pg4 && st0 != st4, "the update's losses: {pg0} vs {pg4}, {st0} vs {st4}");
    assert!(w0 != w4, "the weights after the update");
}

/// The main job's network and losses train: its first 40 updates (41k decisions; the result
/// it is known for takes a million; the schedules' annealing off, so that these updates are
/// the full run's) and the privileged state head's loss, which only the CNN torso and that
/// head can lower, falls by a fifth or more (to 0.49-0.70 of its start on four full runs).
#[test]
fn the_main_jobs_cnn_learns_the_state_from_pixels() {
    let cfg =
        config("ppo_pixel_lander.toml", &["ppo.total_timesteps=40960", "ppo.anneal_lr=false", "ppo.anneal_ent=false"]);
    let mut run = RunDir::create(Some(tmp("main-job-short")), &cfg).unwrap();
    let mut ppo = learner(&cfg, &run, &device(), &SimBackend::cpu(), false).unwrap();
    assert!(ppo.model.aux_state.is_some() && ppo.model.aux.is_some(), "the shipped config's heads");
    train(&mut ppo, &cfg, &mut run, |_| {}).unwrap();
    let csv = std::fs::read_to_string(run.path.join("metrics.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let k = header.iter().position(|h| *h == "losses/aux_state_loss").expect("a state loss column");
    let loss: Vec<f64> = csv.lines().skip(1).map(|l| l.split(',').nth(k).unwrap().parse().unwrap()).collect();
    assert_eq!(loss.len(), 40);
    let (first, last) = (loss[..5].iter().sum::<f64>() / 5.0, loss[35..].iter().sum::<f64>() / 5.0);
    eprintln!("state loss: first five updates {first:.3}, last five {last:.3}");
    assert!(first.is_finite() && last < 0.8 * first, "the state loss went from {first} to {last}: {loss:?}");
    std::fs::remove_dir_all(&run.path).ok();
}

#[test]
fn every_shipped_run_config_loads() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let mut cfg = TrainConfig::load(&path, &[]).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            gpugym::sim::make_cpu(&cfg.env, cfg.algo.num_envs(), 0)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            // The GPU-sized variant is a valid config too.
            cfg.apply_gpu_set().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            n += 1;
        }
    }
    assert!(n >= 5, "{n} run configs");
}

#[test]
fn the_learner_runs_on_burns_wgpu_backend_sharing_the_simulators_device() {
    // On any adapter (lavapipe in CI), tiny shapes only: burn's wgpu backend on a software
    // rasteriser compiles each kernel on first use.
    let Some(ctx) = common::gpu_context() else { return };
    let gpu = gpugym::learn::wgpu_learner_device(&ctx).unwrap();
    // The same weights compute the same policy on both backends.
    let cpu_model = gpugym::learn::ppo::nets::ActorCritic::seeded(3, &device(), |d| {
        gpugym::learn::ppo::nets::ActorCritic::new(4, &[8], 2, false, None, d)
    });
    let record = cpu_model.clone().into_record();
    let gpu_model = gpugym::learn::ppo::nets::ActorCritic::new(4, &[8], 2, false, None, &gpu).load_record(record);
    let obs: Vec<f32> = (0..3 * 4).map(|i| (i as f32 * 0.7).sin()).collect();
    let out = |m: &gpugym::learn::ppo::nets::ActorCritic, d: &Device| {
        let (p, v) = m.policy_value(Tensor::from_data(TensorData::new(obs.clone(), [3, 4]), d));
        let mut all = p.into_data().try_to_vec::<f32>().unwrap();
        all.extend(v.into_data().try_to_vec::<f32>().unwrap());
        all
    };
    let (c, g) = (out(&cpu_model, &device()), out(&gpu_model, &gpu));
    assert!(c.iter().any(|v| v.abs() > 1e-3), "{c:?}");
    for (a, b) in c.iter().zip(&g) {
        assert!((a - b).abs() <= 1e-5 * (1.0 + a.abs()), "flex {a} vs wgpu {b}");
    }
    // One PPO update with the simulator and the learner on the same device.
    let cfg = config(
        "ppo_cartpole.toml",
        &[
            "ppo.num_envs=2",
            "ppo.num_steps=8",
            "ppo.num_minibatches=2",
            "ppo.update_epochs=1",
            "ppo.total_timesteps=16",
            "ppo.hidden=[8]",
        ],
    );
    let mut run = RunDir::create(Some(tmp("wgpu-learner")), &cfg).unwrap();
    let sim = SimBackend { backend: gpugym::Backend::Gpu, ctx: Some(ctx) };
    let mut ppo = learner(&cfg, &run, &gpu, &sim, false).unwrap();
    let mut losses = Vec::new();
    train(&mut ppo, &cfg, &mut run, |m| losses.push(m.get("losses/value_loss").unwrap_or(f64::NAN))).unwrap();
    assert_eq!(ppo.global_step, 16);
    assert!(losses.iter().all(|l| l.is_finite()), "{losses:?}");
    std::fs::remove_dir_all(&run.path).ok();
}

#[test]
fn frame_stacks_reach_the_learners_tensor_on_the_device_as_the_host_path_reads_them() {
    let Some(ctx) = common::gpu_context() else { return };
    let gpu = gpugym::learn::wgpu_learner_device(&ctx).unwrap();
    assert!(gpugym::learn::core::device::FrameGather::supports(&gpu));
    assert!(!gpugym::learn::core::device::FrameGather::supports(&device()), "flex has no wgpu buffers");
    let gather = gpugym::learn::core::device::FrameGather::new(ctx.clone()).unwrap();
    // A short episode limit, so that some instances finish and restart (their stacks are
    // padded with the first frame; their final stacks are the ones before the reset).
    let mut cfg = gpugym::EnvConfig::new("pixel_lander").unwrap();
    cfg.set("max_episode_steps=6").unwrap();
    cfg.set("action_mode=discrete").unwrap();
    let n = 3;
    let (mut env, _) = gpugym::sim::make(&cfg, n, 5, gpugym::Backend::Gpu, Some(ctx.clone())).unwrap();
    let mut finished = 0;
    for step in 0..8u32 {
        let actions: Vec<f32> = (0..n as u32).map(|i| ((i * 5 + step * 7) % 12) as f32).collect();
        env.step(&actions).unwrap();
        let frames = env.device().and_then(|d| d.frames()).expect("a GPU pixel batch exposes its frames");
        let got = gather.gather(&frames, &gpu, false).unwrap();
        assert_eq!(got.dims(), [n, gpugym::learn::nets::PIXEL_OBS]);
        let got = got.into_data().try_to_vec::<f32>().unwrap();
        let mut want = vec![0u8; n * gpugym::learn::nets::PIXEL_OBS];
        env.pixels_into(&mut want).unwrap();
        assert!(want.contains(&255) && want.contains(&128), "rocket and moon drawn");
        assert!(got.iter().zip(&want).all(|(g, w)| *g == *w as f32), "step {step}: the stacks differ");
        let done: Vec<usize> = (0..n).filter(|&i| env.truncated()[i] != 0 || env.terminated()[i] != 0).collect();
        if !done.is_empty() {
            let fin = gather.gather(&env.device().unwrap().frames().unwrap(), &gpu, true).unwrap();
            let fin = fin.into_data().try_to_vec::<f32>().unwrap();
            let mut want = vec![0u8; gpugym::learn::nets::PIXEL_OBS];
            for &i in &done {
                env.final_pixels_into(i, &mut want).unwrap();
                let row = &fin[i * want.len()..(i + 1) * want.len()];
                assert!(row.iter().zip(&want).all(|(g, w)| *g == *w as f32), "step {step}: final stack {i} differs");
                finished += 1;
            }
        }
    }
    assert!(finished >= n, "every instance finished an episode ({finished})");
}

#[test]
fn the_device_samplers_noise_is_the_host_rngs() {
    // The noise kernel draws the simulator's counter-based RNG on the GPU: the same floats as
    // `rng::open_uniform` on the host, all inside (0, 1).
    let Some(ctx) = common::gpu_context() else { return };
    let gpu = gpugym::learn::wgpu_learner_device(&ctx).unwrap();
    let fill = gpugym::learn::core::device::NoiseFill::new(ctx).unwrap();
    for (key, rows, cols) in [(11u32, 3usize, 12usize), (0xDEAD_BEEF, 70, 4)] {
        let got = fill.noise(key, rows, cols, &gpu).unwrap().into_data().try_to_vec::<f32>().unwrap();
        let want = gpugym::learn::core::device::host_noise(key, rows, cols, &device().without_autodiff());
        assert_eq!(got, want.into_data().try_to_vec::<f32>().unwrap(), "key {key:#x}");
        assert!(got.iter().all(|&u| u > 0.0 && u < 1.0));
    }
}

/// The pixel-lander config cut to one update of `envs` x `steps` (lavapipe-sized), with
/// episodes truncated after 3 decisions (12 physics steps at repeat 4), the privileged state
/// head's weight `aux_state`.
fn tiny_pixel_config(envs: usize, steps: usize, minibatches: usize, aux_state: f32) -> TrainConfig {
    let sets = [
        format!("ppo.aux_state_coef={aux_state}"),
        format!("ppo.num_envs={envs}"),
        format!("ppo.num_steps={steps}"),
        format!("ppo.num_minibatches={minibatches}"),
        "ppo.update_epochs=1".into(),
        format!("ppo.total_timesteps={}", envs * steps),
        "env.params.max_episode_steps=12".into(),
    ];
    no_teacher(config("ppo_pixel_lander.toml", &sets.iter().map(String::as_str).collect::<Vec<_>>()))
}

#[test]
fn a_pixel_update_with_frames_kept_on_the_device_equals_one_through_the_host() {
    // lavapipe in CI: two instances, four steps, the CNN on burn's wgpu backend.
    let Some(ctx) = common::gpu_context() else { return };
    let gpu = gpugym::learn::wgpu_learner_device(&ctx).unwrap();
    // With the privileged state head too, whose targets each step reads back: its rollouts
    // cannot be deferred, so it gathers frames on the device and samples on the host.
    for aux_state in [0.0, 1.0] {
        a_pixel_update_on_the_device_equals_the_hosts(&ctx, &gpu, aux_state);
    }
}

fn a_pixel_update_on_the_device_equals_the_hosts(
    ctx: &std::sync::Arc<gpugym::sim::gpu::GpuContext>,
    gpu: &Device,
    aux_state: f32,
) {
    let cfg = tiny_pixel_config(2, 4, 2, aux_state);
    let sim = SimBackend { backend: gpugym::Backend::Gpu, ctx: Some(ctx.clone()) };
    let run_one = |device_obs: bool| {
        let run = RunDir::create(Some(tmp(&format!("device-obs-{device_obs}-{aux_state}"))), &cfg).unwrap();
        let mut ppo = learner(&cfg, &run, gpu, &sim, false).unwrap();
        if aux_state > 0.0 {
            assert_eq!(ppo.mode(), RolloutMode::DeviceObservations, "the default with the state head");
            let e = ppo.set_mode(RolloutMode::Device).expect_err("no deferred rollout").to_string();
            assert!(e.contains("aux_state_coef"), "{e}");
        } else {
            assert_eq!(ppo.mode(), RolloutMode::Device, "the default on a shared GPU device");
        }
        // Host sampling on both sides: the same draws, so the updates must agree.
        let mode = if device_obs { RolloutMode::DeviceObservations } else { RolloutMode::Host };
        ppo.set_mode(mode).unwrap();
        assert_eq!(ppo.mode(), mode);
        let m = ppo.iterate().unwrap();
        std::fs::remove_dir_all(&run.path).ok();
        let mut v: Vec<f64> = ["losses/value_loss", "losses/policy_loss", "losses/entropy", "losses/approx_kl"]
            .map(|k| m.get(k).unwrap_or(f64::NAN))
            .into();
        if aux_state > 0.0 {
            v.push(m.get("losses/aux_state_loss").unwrap_or(f64::NAN));
        }
        v
    };
    let (dev, host) = (run_one(true), run_one(false));
    assert!(dev.iter().all(|v| v.is_finite()) && dev[0] > 0.0, "{dev:?}");
    for (d, h) in dev.iter().zip(&host) {
        assert!((d - h).abs() <= 1e-5 * (1.0 + h.abs()), "device path {dev:?} vs host path {host:?}");
    }
}

#[test]
fn a_rollout_with_actions_sampled_and_stepped_on_the_device_replays_on_the_cpu() {
    // The whole rollout on the device (frames gathered, actions sampled on the GPU and
    // copied into the batch, outputs logged there): its actions, replayed through the CPU
    // reference from the same seed, give the rewards and episode ends it recorded.
    let Some(ctx) = common::gpu_context() else { return };
    let gpu = gpugym::learn::wgpu_learner_device(&ctx).unwrap();
    let cfg = tiny_pixel_config(3, 6, 1, 0.0);
    let sim = SimBackend { backend: gpugym::Backend::Gpu, ctx: Some(ctx) };
    let run = RunDir::create(Some(tmp("device-actions")), &cfg).unwrap();
    let mut ppo = learner(&cfg, &run, &gpu, &sim, false).unwrap();
    assert_eq!(ppo.mode(), RolloutMode::Device);
    let m = ppo.iterate().unwrap();
    std::fs::remove_dir_all(&run.path).ok();
    for k in ["losses/value_loss", "losses/policy_loss", "losses/entropy", "losses/aux_reward_loss"] {
        assert!(m.get(k).is_some_and(|v| v.is_finite()), "{k}: {:?}", m.get(k));
    }
    assert_eq!(m.get("charts/episodes"), Some(6.0), "two truncations per instance");
    let log = ppo.last_rollout().clone();
    let (n, steps) = (3, 6);
    assert_eq!((log.actions.len(), log.rewards.len()), (n * steps, n * steps));
    let distinct: std::collections::BTreeSet<u32> = log.actions.iter().map(|a| *a as u32).collect();
    assert!(distinct.len() >= 4, "a fresh policy's samples vary: {:?}", log.actions);
    let mut cpu = gpugym::sim::make_cpu(&cfg.env, n, cfg.run.seed as u32).unwrap();
    for t in 0..steps {
        cpu.step(&log.actions[t * n..(t + 1) * n]).unwrap();
        for i in 0..n {
            let (want, got) = (cpu.rewards()[i], log.rewards[t * n + i]);
            assert!(
                (want - got).abs() <= 1e-4 * (want.abs() + 1.0),
                "step {t} instance {i}: reward {got} vs cpu {want}"
            );
            assert_eq!(log.dones[t * n + i], (cpu.terminated()[i] | cpu.truncated()[i]), "step {t} instance {i}");
        }
    }
    assert!(log.dones.iter().filter(|&&d| d != 0).count() == 2 * n);
}

#[test]
fn learners_started_at_once_in_one_process_train_alike_from_the_same_seed() {
    // burn's RNG is process-wide and its parameters initialise lazily: learners built on
    // several threads at once must still draw their weights from their own seeds only.
    let cfg = config("ppo_cartpole.toml", &["ppo.total_timesteps=2048", "ppo.num_envs=4", "ppo.num_steps=128"]);
    let run = |seed: u64| {
        let cfg = cfg.clone();
        std::thread::spawn(move || {
            let env = gpugym::sim::make_cpu(&cfg.env, cfg.algo.num_envs(), 1).unwrap();
            let mut ppo = Ppo::new(cfg.algo.ppo().unwrap().clone(), env, device(), seed).unwrap();
            (0..4)
                .map(|_| {
                    let m = ppo.iterate().unwrap();
                    ["losses/value_loss", "losses/policy_loss", "losses/approx_kl"].map(|k| m.get(k).unwrap())
                })
                .collect::<Vec<_>>()
        })
    };
    for _ in 0..3 {
        let threads: Vec<_> = [7, 7, 8, 7, 8].into_iter().map(run).collect();
        let out: Vec<_> = threads.into_iter().map(|t| t.join().unwrap()).collect();
        assert_eq!(out[0], out[1], "seed 7 on two threads");
        assert_eq!(out[0], out[3], "seed 7 on a third thread");
        assert_eq!(out[2], out[4], "seed 8 on two threads");
        assert_ne!(out[0], out[2], "seeds 7 and 8 differ");
    }
}

#[test]
fn ppo_lands_gymnasiums_lunar_lander_with_the_shipped_config() {
    // A random policy scores about -180 and crashes; Gymnasium's "solved" is 200, which the
    // config reaches on seeds 1-5 (207-225, docs/TRAINING.md). Held here with room for other
    // seeds and CPU kinds: 150, and some episodes ending asleep on the pad.
    let (_, _, report) = train_shipped("ppo_lunar_lander.toml");
    eprintln!("lunar_lander: {}", report.summary());
    assert!(report.mean_return >= 150.0, "{}", report.summary());
    assert!(report.mean_metric.expect("lunar_lander reports its landings") >= 0.3, "{}", report.summary());
}

/// The shipped teacher config's path, absolute (a relative one is read from the working
/// directory).
fn teacher_config() -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/ppo_pixel_lander_teacher.toml");
    p.display().to_string()
}

/// A small pixel student of `[ppo.distill]` with `teacher`: 8 instances x 32 steps, one
/// epoch, no auxiliary heads, a constant distillation weight of 5.
fn tiny_student(teacher: &str, updates: usize, extra: &[&str]) -> TrainConfig {
    let sets: Vec<String> = [
        format!("ppo.distill.teacher={teacher}"),
        "ppo.distill.coef=5.0".into(),
        "ppo.distill.anneal_fraction=0".into(),
        "ppo.aux_state_coef=0".into(),
        "ppo.aux_reward_coef=0".into(),
        "ppo.num_envs=8".into(),
        "ppo.num_steps=32".into(),
        "ppo.num_minibatches=2".into(),
        "ppo.anneal_lr=false".into(),
        format!("ppo.total_timesteps={}", 8 * 32 * updates),
    ]
    .into_iter()
    .chain(extra.iter().map(|s| s.to_string()))
    .collect();
    config("ppo_pixel_lander.toml", &sets.iter().map(String::as_str).collect::<Vec<_>>())
}

/// `[ppo.distill]` with a teacher config: the teacher is trained first into the run's
/// `teacher/` (with the student's seed, to its budget), then labels the pixel student's
/// observations from their states; the student ends much closer to it (KL divergence) than
/// the same run whose distillation weight is too small to train. A resumed run reuses the
/// trained teacher.
#[test]
fn a_pixel_student_learns_to_act_like_its_state_teacher() {
    let sim = SimBackend::cpu();
    let kl_of = |coef: &str, name: &str| -> (Vec<f64>, RunDir) {
        let cfg = tiny_student(&teacher_config(), 20, &["run.seed=3", coef]);
        let mut run = RunDir::create(Some(tmp(name)), &cfg).unwrap();
        let mut t = gpugym::learn::open_trainer(&cfg, &run, &device(), &sim, false).unwrap();
        let notes = t.prepare_training().unwrap();
        assert!(notes.iter().any(|n| n.contains("distillation teacher") && n.contains("teacher")), "{notes:?}");
        train(t.as_mut(), &cfg, &mut run, |_| {}).unwrap();
        let csv = std::fs::read_to_string(run.path.join("metrics.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let k = header.iter().position(|h| *h == "losses/distill_kl").expect("a distillation column");
        let kl: Vec<f64> = csv.lines().skip(1).map(|l| l.split(',').nth(k).unwrap().parse().unwrap()).collect();
        assert_eq!(kl.len(), 20);
        (kl, run)
    };
    let (kl, run) = kl_of("ppo.distill.coef=5.0", "distill");
    let (control, control_run) = kl_of("ppo.distill.coef=1e-6", "distill-control");
    std::fs::remove_dir_all(&control_run.path).ok();
    let last = |v: &[f64]| v[15..].iter().sum::<f64>() / 5.0;
    eprintln!("distillation KL over the last five updates: {:.3}, without its weight {:.3}", last(&kl), last(&control));
    assert!(last(&kl) < 0.7 * last(&control), "KL {kl:?} against {control:?}");
    let (_, teacher_cfg) = RunDir::open(&run.path.join("teacher")).unwrap();
    assert_eq!(teacher_cfg.run.seed, 3, "the teacher trains with the student's seed");
    let teacher_metrics = std::fs::read_to_string(run.path.join("teacher/metrics.csv")).unwrap();
    assert_eq!(teacher_metrics.lines().count() - 1, teacher_cfg.algo.on_policy().unwrap().num_updates());
    // Resumed, the teacher is the one trained (its metrics are not appended to).
    let (run2, cfg2) = RunDir::open(&run.path).unwrap();
    let mut t2 = gpugym::learn::open_trainer(&cfg2, &run2, &device(), &sim, true).unwrap();
    t2.prepare_training().unwrap();
    assert_eq!(std::fs::read_to_string(run.path.join("teacher/metrics.csv")).unwrap(), teacher_metrics);
    std::fs::remove_dir_all(&run.path).ok();
}

/// Every teacher that cannot teach this student is refused, naming `ppo.distill.teacher`
/// and why: another env, another algorithm, a missing run or checkpoint, a pixel teacher,
/// another action space, other env params; and a state student is refused by name.
#[test]
fn teachers_that_cannot_teach_are_refused_by_name() {
    let sim = SimBackend::cpu();
    let refusal = |teacher: &str, extra: &[&str]| -> String {
        let cfg = tiny_student(teacher, 1, extra);
        let run = RunDir::create(Some(tmp("distill-refused")), &cfg).unwrap();
        let e = match gpugym::learn::open_trainer(&cfg, &run, &device(), &sim, false) {
            Ok(mut t) => t.prepare_training().map(|_| ()).unwrap_err().to_string(),
            Err(e) => e.to_string(),
        };
        std::fs::remove_dir_all(&run.path).ok();
        e
    };
    // A trained teacher run from a shipped config with overrides (one update).
    let teacher_run = |name: &str, cfg: TrainConfig| -> String {
        let dir = tmp(name);
        let mut run = RunDir::create(Some(dir.clone()), &cfg).unwrap();
        let mut t = gpugym::learn::open_trainer(&cfg, &run, &device(), &sim, false).unwrap();
        train(t.as_mut(), &cfg, &mut run, |_| {}).unwrap();
        dir.display().to_string()
    };
    let short = ["ppo.total_timesteps=2048"];
    let moon = teacher_run("teacher-moon", config("ppo_moon.toml", &short));
    let continuous = teacher_run(
        "teacher-continuous",
        config("ppo_pixel_lander_teacher.toml", &["ppo.total_timesteps=2048", "env.params.action_mode=continuous"]),
    );
    let unshaped = teacher_run(
        "teacher-unshaped",
        config("ppo_pixel_lander_teacher.toml", &["ppo.total_timesteps=2048", "env.params.shaped=false"]),
    );
    let pixels = teacher_run(
        "teacher-pixels",
        no_teacher(config(
            "ppo_pixel_lander.toml",
            &["ppo.total_timesteps=64", "ppo.num_envs=2", "ppo.num_steps=32", "ppo.num_minibatches=1"],
        )),
    );
    let untrained = tmp("teacher-untrained");
    RunDir::create(Some(untrained.clone()), &config("ppo_pixel_lander_teacher.toml", &[])).unwrap();
    let dqn = tmp("teacher-dqn");
    RunDir::create(Some(dqn.clone()), &config("dqn_pixel_lander.toml", &[])).unwrap();
    let dqn_config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/dqn_pixel_lander.toml");
    let nowhere = tmp("teacher-nowhere");
    for (teacher, extra, want) in [
        (moon.as_str(), &[][..], "trained on `moon`, the student on `pixel_lander`"),
        (&continuous, &[], "acts in"),
        (&unshaped, &[], "env.params"),
        (&pixels, &[], "a teacher observes the env's state"),
        (&untrained.display().to_string(), &[], "checkpoint.bin"),
        (&dqn.display().to_string(), &[], "trained by `dqn`"),
        (&dqn_config.display().to_string(), &[], "trains with `dqn`"),
        (&nowhere.display().to_string(), &[], "no such run directory"),
    ] {
        let e = refusal(teacher, extra);
        assert!(e.contains("ppo.distill.teacher") && e.contains(want), "{teacher}: {e}");
    }
    let state = refusal(&moon, &["env.obs=state"]);
    assert!(state.contains("ppo.distill") && state.contains("pixel policy"), "{state}");
    for d in [&moon, &continuous, &unshaped, &pixels] {
        std::fs::remove_dir_all(d).ok();
    }
    for d in [untrained, dqn] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// A relative teacher path in a config file is read from the file's directory, so the main
/// job runs from any working directory; one given with `--set` stays as given (read from
/// the working directory).
#[test]
fn a_teacher_path_in_a_config_file_is_read_from_the_files_directory() {
    let teacher = |cfg: &TrainConfig| cfg.algo.ppo().and_then(|p| p.distill.clone()).expect("a teacher").teacher;
    let got = teacher(&config("ppo_pixel_lander.toml", &[]));
    let want = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/ppo_pixel_lander_teacher.toml");
    assert!(std::path::Path::new(&got).is_absolute(), "{got}");
    assert_eq!(std::fs::canonicalize(&got).unwrap(), std::fs::canonicalize(want).unwrap());
    assert_eq!(teacher(&config("ppo_pixel_lander.toml", &["ppo.distill.teacher=runs/t"])), "runs/t");
}
