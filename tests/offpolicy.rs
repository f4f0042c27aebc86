//! The off-policy learners (DQN, SAC continuous and discrete, TD3, DDPG) reach known-good
//! results with the shipped configs (release-mode tests, burn's CPU backend), their replay
//! buffer holds what the batch showed, and their runs checkpoint, resume and refuse bad input.
#![cfg(feature = "learn")]

mod common;

use common::learn::{config, device, open_error, tmp};

use gpugym::learn::config::TrainConfig;
use gpugym::learn::core::dist::Sampling;
use gpugym::learn::offpolicy::Collector;
use gpugym::learn::run::RunDir;
use gpugym::learn::{SimBackend, Trainer, evaluate, open_trainer, save_checkpoint, train};
use rand::SeedableRng;

/// Train a config to its budget on the CPU: the trainer and its 100-episode deterministic
/// evaluation.
fn train_config(cfg: &TrainConfig, name: &str) -> (Box<dyn Trainer>, gpugym::learn::EvalReport) {
    let mut run = RunDir::create(Some(tmp(name)), cfg).unwrap();
    let sim = SimBackend::cpu();
    let mut t = open_trainer(cfg, &run, &device(), &sim, false).unwrap();
    let start = std::time::Instant::now();
    train(t.as_mut(), cfg, &mut run, |_| {}).unwrap();
    let report = evaluate(t.policy().unwrap().as_ref(), cfg, &sim, 100, false).unwrap();
    eprintln!("{name}: {} steps in {:.1} s, {}", t.global_step(), start.elapsed().as_secs_f64(), report.summary());
    std::fs::remove_dir_all(&run.path).ok();
    (t, report)
}

#[test]
fn dqn_solves_cartpole_with_the_shipped_config() {
    let cfg = config("dqn_cartpole.toml", &[]);
    let (_, report) = train_config(&cfg, "dqn-cartpole");
    assert!(report.mean_return >= 475.0, "{}", report.summary());
}

#[test]
fn discrete_sac_solves_cartpole_with_the_shipped_config() {
    let cfg = config("sac_cartpole_discrete.toml", &[]);
    let (_, report) = train_config(&cfg, "sac-cartpole");
    assert!(report.mean_return >= 475.0, "{}", report.summary());
}

/// SAC's deterministic policy on the planar quadcopter, from starts spread 100 units around
/// its target on each axis: no crash in any of 100 episodes of 500 steps (the untrained
/// policy's episodes crash after 110 steps on average). This is what holds on every seed measured (seeds 1-5 on
/// AVX-512, seed 1 on AVX2). How close it hovers, the documented goal (a mean distance under
/// 10 units over steps 250-500 of every episode), depends on the seed and the CPU's float
/// order, so it is printed, not asserted: docs/TRAINING.md has the rates, and
/// `benches/learning_seeds.sh` prints it per seed.
#[test]
fn sac_flies_the_planar_quadcopter_without_a_crash() {
    let file = "sac_quadcopter_planar.toml";
    let cfg = config(file, &[]);
    let (t, report) = train_config(&cfg, file);
    assert_eq!(report.full_length_rate, 1.0, "{file}: {}", report.summary());
    let mut eval_cfg = cfg.clone();
    for s in &cfg.run.eval_set {
        eval_cfg.env.set(s).unwrap();
    }
    let n = 100;
    let (mut env, _) = gpugym::sim::make(&eval_cfg.env, n, 99, gpugym::Backend::Cpu, None).unwrap();
    let policy = t.policy().unwrap();
    let mut late = vec![0.0f64; n];
    for step in 0..500 {
        let a = policy.act(env.obs(), n, Sampling::Mode).unwrap();
        env.step(&a).unwrap();
        assert!(env.terminated().iter().all(|&x| x == 0), "{file}: crashed at step {step}");
        if step >= 250 {
            for (i, o) in env.obs().chunks(6).enumerate() {
                late[i] += 300.0 * ((o[0] * o[0] + o[1] * o[1]) as f64).sqrt() / 250.0;
            }
        }
    }
    let worst = late.iter().cloned().fold(0.0, f64::max);
    let mean = late.iter().sum::<f64>() / n as f64;
    eprintln!("{file}: distance over steps 250-500: mean {mean:.2}, worst episode {worst:.2} (the goal: < 10)");
}

/// With the moon's continuous controls: at least 8 moon hits per 2000-step episode of the
/// deterministic policy (PPO's discrete config gets 12.6).
fn assert_chases_the_moon(file: &str) {
    let (_, report) = train_config(&config(file, &[]), file);
    assert!(report.mean_metric.is_some_and(|h| h >= 8.0), "{file}: {}", report.summary());
}

#[test]
fn sac_chases_the_moon_with_continuous_actions() {
    assert_chases_the_moon("sac_moon.toml");
}

#[test]
fn td3_chases_the_moon() {
    assert_chases_the_moon("td3_moon.toml");
}

#[test]
fn ddpg_chases_the_moon() {
    assert_chases_the_moon("ddpg_moon.toml");
}

/// The replay buffer on a real pixel batch: every sampled (stack, next stack) pair is one the
/// batch showed, next stacks of finished episodes are their final stacks, and nothing is
/// sampled from past the buffer's window.
#[test]
fn pixel_replay_samples_are_the_stacks_the_batch_showed() {
    let cfg = config("ppo_pixel_lander.toml", &["env.params.max_episode_steps=9"]);
    let (env, _) = gpugym::sim::make(&cfg.env, 3, 5, gpugym::Backend::Cpu, None).unwrap();
    let mut col = Collector::new(env, "dqn.buffer_size", 3 * 40).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let stack = |v: &[f32]| v.iter().map(|&x| x as u8).collect::<Vec<u8>>();
    let mut seen = std::collections::HashSet::new();
    let mut px = vec![0u8; 4 * 64 * 64];
    for _ in 0..100 {
        let before: Vec<Vec<u8>> = col.obs.chunks(4 * 64 * 64).map(stack).collect();
        let actions = col.random_actions(&mut rng);
        col.step(&actions).unwrap();
        let out = col.env.outputs().clone();
        for i in 0..3 {
            let next = if out.done(i) {
                col.env.final_pixels_into(i, &mut px).unwrap();
                px.clone()
            } else {
                stack(&col.obs[i * 4 * 64 * 64..(i + 1) * 4 * 64 * 64])
            };
            seen.insert((before[i].clone(), next, out.rewards[i].to_bits(), actions[i].to_bits()));
        }
    }
    assert_eq!(col.replay.len(), 120);
    let b = col.replay.sample(300, &mut rng);
    let n = 4 * 64 * 64;
    for j in 0..300 {
        let key = (
            stack(&b.obs[j * n..(j + 1) * n]),
            stack(&b.next_obs[j * n..(j + 1) * n]),
            b.rewards[j].to_bits(),
            b.actions[j].to_bits(),
        );
        assert!(seen.contains(&key), "sample {j} is no transition the batch showed");
    }
    assert!(b.obs.iter().any(|&p| p > 0.0), "the stacks show something");
}

/// On a learner on burn's wgpu backend (lavapipe in CI) a pixel buffer keeps its frames on the
/// device and gathers minibatches there: the same stacks, actions and rewards as the host
/// sampler draws with the same seed, over a ring that has wrapped. A CPU learner keeps none,
/// and neither does a GPU one with `run.replay_on_device = false`.
#[test]
fn a_wgpu_learner_gathers_pixel_minibatches_on_its_device_as_the_host_does() {
    let Some(ctx) = common::gpu_context() else { return };
    let gpu = gpugym::learn::wgpu_learner_device(&ctx).unwrap();
    let cfg = config("ppo_pixel_lander.toml", &["env.params.max_episode_steps=9"]);
    let make = || gpugym::sim::make(&cfg.env, 3, 5, gpugym::Backend::Cpu, None).unwrap().0;
    let on_device = |c: &Collector| c.replay.describe().contains("on the learner's device");
    let mut host = Collector::for_learner(make(), "dqn.buffer_size", 3 * 40, &device(), true).unwrap();
    let mut dev = Collector::for_learner(make(), "dqn.buffer_size", 3 * 40, &gpu, true).unwrap();
    assert!(on_device(&dev) && !on_device(&host), "{}", dev.replay.describe());
    let off = Collector::for_learner(make(), "dqn.buffer_size", 3 * 40, &gpu, false).unwrap();
    assert!(!on_device(&off), "run.replay_on_device = false: {}", off.replay.describe());
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    for _ in 0..60 {
        let actions = host.random_actions(&mut rng);
        host.step(&actions).unwrap();
        dev.step(&actions).unwrap();
    }
    let b = host.replay.sample(64, &mut rand::rngs::StdRng::seed_from_u64(2));
    let m = dev.replay.minibatch(64, &mut rand::rngs::StdRng::seed_from_u64(2), &gpu);
    assert!(m.obs.is_autodiff() && !m.next_obs.is_autodiff());
    let floats = |t: burn::prelude::Tensor<2>| t.into_data().try_to_vec::<f32>().unwrap();
    assert!(b.obs.iter().any(|&p| p > 0.0), "the stacks show something");
    assert!(floats(m.obs) == b.obs, "observations");
    assert!(floats(m.next_obs) == b.next_obs, "next observations");
    assert_eq!((m.actions, m.rewards, m.terminated), (b.actions, b.rewards, b.terminated));
    // Split over tensors of 7 frames (a device whose buffers hold 28 KiB), the frames held so
    // far copied there: a minibatch gathers from several and comes back in its order.
    dev.replay.keep_frames_in_chunks(&gpu, Some(7));
    let m = dev.replay.minibatch(64, &mut rand::rngs::StdRng::seed_from_u64(2), &gpu);
    assert!(floats(m.obs) == b.obs && floats(m.next_obs) == b.next_obs, "gathered from chunks");
}

/// A run stops and resumes: weights, optimiser and counters come back from the checkpoint, the
/// replay buffer from replay.bin (a damaged one is refused, naming it); with
/// `run.save_replay = false` there is none and the resumed run fills the buffer again.
#[test]
fn an_off_policy_run_resumes_with_its_replay_buffer() {
    // DQN, continuous SAC, TD3 and DDPG on both update paths (burn's optimisers and the fused
    // ones' flat Adam), discrete SAC.
    for (algo, path) in [
        ("dqn_cartpole.toml", "dqn.fused=false"),
        ("dqn_cartpole.toml", "dqn.fused=true"),
        ("sac_cartpole_discrete.toml", "run.seed=1"),
        ("sac_quadcopter_planar.toml", "sac.fused=true"),
        ("sac_quadcopter_planar.toml", "sac.fused=false"),
        ("td3_quadcopter_planar.toml", "td3.fused=true"),
        ("td3_quadcopter_planar.toml", "td3.fused=false"),
        ("ddpg_moon.toml", "ddpg.fused=true"),
        ("ddpg_moon.toml", "ddpg.fused=false"),
    ] {
        let table = algo.split('_').next().unwrap();
        let (budget, starts) = (format!("{table}.total_timesteps=6000"), format!("{table}.learning_starts=2000"));
        let small = if algo.contains("_quad") || algo.contains("_moon") {
            format!("{table}.hidden=[32,32]")
        } else {
            "run.seed=1".into()
        };
        let (budget, starts, small) = (budget.as_str(), starts.as_str(), small.as_str());
        let (file, cfg) = (algo, config(algo, &[budget, starts, "run.checkpoint_every=3", small, path]));
        let algo = &format!("{algo} {path}");
        let dir = tmp(&format!("resume-{}", algo.replace([' ', '='], "-")));
        let mut run = RunDir::create(Some(dir.clone()), &cfg).unwrap();
        let sim = SimBackend::cpu();
        let mut t = open_trainer(&cfg, &run, &device(), &sim, false).unwrap();
        for _ in 0..3 {
            let m = t.iterate().unwrap();
            run.log(&m).unwrap();
        }
        save_checkpoint(t.as_ref(), &cfg, &run).unwrap();
        assert!(run.replay_path().exists(), "{algo}: replay.bin written");
        let obs_len = if algo.contains("_quad") {
            6
        } else if algo.contains("_moon") {
            8
        } else {
            4
        };
        let obs: Vec<f32> = (0..2 * obs_len).map(|i| ((i * 7) % 5) as f32 * 0.05 - 0.1).collect();
        let acts = |t: &dyn Trainer| t.policy().unwrap().act(&obs, 2, Sampling::Mode).unwrap();
        let mut resumed = open_trainer(&cfg, &run, &device(), &sim, true).unwrap();
        let said = resumed.prepare_training().unwrap();
        assert!(said.len() == 1 && said[0].contains("restored 3000 transitions"), "{algo}: {said:?}");
        assert_eq!((resumed.iteration(), resumed.global_step()), (3, 3000), "{algo}");
        assert_eq!(acts(resumed.as_ref()), acts(t.as_ref()), "{algo}: the same policy");
        resumed.iterate().unwrap();
        assert_eq!(resumed.global_step(), 4000);
        // The other update path cannot take this optimiser state: an error saying which resumes.
        if let Some((key, fused)) = path.split_once(".fused=") {
            let other = format!("{key}.fused={}", fused != "true");
            let cfg = config(file, &[budget, starts, "run.checkpoint_every=3", small, &other]);
            let e =
                open_trainer(&cfg, &run, &device(), &sim, true).err().expect("the other path is refused").to_string();
            assert!(e.contains(&format!("--set {path}")), "{algo}: {e}");
        }
        // A damaged replay file is an error naming it.
        let path = run.replay_path();
        let mut bytes = std::fs::read(&path).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0x5a;
        std::fs::write(&path, &bytes).unwrap();
        let mut bad = open_trainer(&cfg, &run, &device(), &sim, true).unwrap();
        let e = bad.iterate().expect_err("a damaged replay.bin is refused").to_string();
        assert!(e.contains("replay.bin"), "{algo}: {e}");
        // Without a saved buffer: resumes, and learning waits for a minibatch again.
        std::fs::remove_file(&path).unwrap();
        let mut cfg2 = cfg.clone();
        cfg2.run.save_replay = false;
        save_checkpoint(t.as_ref(), &cfg2, &run).unwrap();
        assert!(!path.exists(), "run.save_replay = false writes no replay.bin");
        let mut fresh = open_trainer(&cfg2, &run, &device(), &sim, true).unwrap();
        let said = fresh.prepare_training().unwrap();
        assert!(said.len() == 1 && said[0].contains("none saved"), "{algo}: {said:?}");
        let m = fresh.iterate().unwrap();
        assert!(m.get("charts/SPS").is_some_and(|s| s > 0.0));
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// Two runs of one config and seed log the same metrics (the timing columns aside); another
/// seed logs others (SAC and TD3).
#[test]
fn the_same_seed_gives_the_same_off_policy_run() {
    let run = |table: &str, seed: u64| -> Vec<Vec<(String, u64)>> {
        let cfg = config(
            &format!("{table}_quadcopter_planar.toml"),
            &[
                &format!("{table}.total_timesteps=3000"),
                &format!("{table}.learning_starts=1000"),
                &format!("{table}.hidden=[32,32]"),
                &format!("run.seed={seed}"),
            ],
        );
        let dir = tmp(&format!("det-{table}-{seed}-{}", rand::random::<u32>()));
        let run = RunDir::create(Some(dir.clone()), &cfg).unwrap();
        let mut t = open_trainer(&cfg, &run, &device(), &SimBackend::cpu(), false).unwrap();
        let mut rows = Vec::new();
        while !t.finished() {
            let m = t.iterate().unwrap();
            rows.push(
                m.values
                    .iter()
                    .filter(|(k, _)| *k != "charts/SPS")
                    .map(|(k, v)| (k.to_string(), v.to_bits()))
                    .collect(),
            );
        }
        std::fs::remove_dir_all(&dir).ok();
        rows
    };
    for table in ["sac", "td3"] {
        let a = run(table, 4);
        assert_eq!(a.len(), 3);
        let finite = |k: &str| a[2].iter().any(|(key, v)| key == k && f64::from_bits(*v).is_finite());
        assert!(finite("losses/qf1_loss") && finite("losses/actor_loss"), "{table}: {:?}", a[2]);
        assert_eq!(a, run(table, 4), "{table}: same seed, same metrics");
        assert_ne!(a, run(table, 5), "{table}: another seed, other metrics");
    }
}

/// Discrete SAC (a torso per network, and one shared), DQN and TD3 on pixels (Nature-CNN
/// torsos): a few updates, finite losses; the shared-torso SAC resumes acting as it did.
#[test]
fn pixel_sac_dqn_and_td3_update_their_cnns() {
    let sac = |encoder: &'static str| {
        vec![
            "sac.num_envs=4",
            "sac.total_timesteps=1000",
            "sac.learning_starts=200",
            "sac.batch_size=16",
            "sac.buffer_size=400",
            "sac.gradient_steps=1",
            "sac.train_freq=25",
            encoder,
        ]
    };
    for (name, file, sets) in [
        ("sac", "sac_pixel_lander.toml", sac("sac.encoder=\"separate\"")),
        ("sac", "sac_pixel_lander.toml", sac("sac.encoder=\"shared\"")),
        (
            "dqn",
            "dqn_pixel_lander.toml",
            vec![
                "dqn.num_envs=4",
                "dqn.total_timesteps=1000",
                "dqn.learning_starts=200",
                "dqn.batch_size=16",
                "dqn.buffer_size=400",
                "dqn.gradient_steps=1",
                "dqn.train_frequency=25",
            ],
        ),
        (
            // The moon's continuous controls, from pixels.
            "td3",
            "td3_moon.toml",
            vec![
                "env.env=\"pixel_lander\"",
                "env.obs=\"pixels\"",
                "td3.num_envs=4",
                "td3.total_timesteps=1000",
                "td3.learning_starts=200",
                "td3.batch_size=16",
                "td3.buffer_size=400",
                "td3.gradient_steps=1",
                "td3.train_freq=25",
            ],
        ),
    ] {
        let mut cfg = config(file, &sets);
        cfg.env.set("params.max_episode_steps=30").unwrap();
        let dir = tmp(&format!("pixels-{name}"));
        let mut run = RunDir::create(Some(dir.clone()), &cfg).unwrap();
        let mut t = open_trainer(&cfg, &run, &device(), &SimBackend::cpu(), false).unwrap();
        assert!(t.notes().iter().any(|l| l.contains("frames stored once")), "{:?}", t.notes());
        let m = t.iterate().unwrap();
        run.log(&m).unwrap();
        let key = if name == "dqn" { "losses/td_loss" } else { "losses/qf1_loss" };
        let loss = m.get(key).unwrap();
        assert!(loss.is_finite() && loss > 0.0, "{name}: {key} = {loss}");
        let report = evaluate(t.policy().unwrap().as_ref(), &cfg, &SimBackend::cpu(), 2, true).unwrap();
        assert_eq!(report.mean_length, 30.0);
        let shared = t.notes().iter().any(|l| l.contains("shared by the critics"));
        assert_eq!(shared, sets.contains(&"sac.encoder=\"shared\""), "{:?}", t.notes());
        if shared {
            save_checkpoint(t.as_ref(), &cfg, &run).unwrap();
            let resumed = open_trainer(&cfg, &run, &device(), &SimBackend::cpu(), true).unwrap();
            let obs: Vec<f32> = (0..2 * 4 * 64 * 64).map(|i| (i * 37 % 256) as f32).collect();
            let acts = |t: &dyn Trainer| t.policy().unwrap().act(&obs, 2, Sampling::Mode).unwrap();
            assert_eq!(acts(resumed.as_ref()), acts(t.as_ref()), "the resumed shared-torso actor acts the same");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn off_policy_config_errors_name_the_key() {
    let load = |name: &str, sets: &[&str]| -> String {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(name);
        let cfg = match TrainConfig::load(&path, &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>()) {
            Err(e) => return e.to_string(),
            Ok(c) => c,
        };
        let dir = tmp("errors");
        let run = RunDir::create(Some(dir.clone()), &cfg).unwrap();
        let e = open_trainer(&cfg, &run, &device(), &SimBackend::cpu(), false).err().map(|e| e.to_string());
        std::fs::remove_dir_all(&dir).ok();
        e.unwrap_or_default()
    };
    let e = load("dqn_cartpole.toml", &["dqn.buffer_size=2"]);
    assert!(e.contains("dqn.buffer_size") && e.contains("batch_size"), "{e}");
    let e = load("sac_quadcopter_planar.toml", &["sac.tau=0"]);
    assert!(e.contains("sac.tau"), "{e}");
    for (config, key) in [
        ("dqn_cartpole.toml", "dqn.n_steps"),
        ("dqn_cartpole.toml", "dqn.batch_size"),
        ("sac_quadcopter_planar.toml", "sac.policy_frequency"),
        ("sac_quadcopter_planar.toml", "sac.num_envs"),
        ("td3_moon.toml", "td3.policy_frequency"),
        ("ddpg_moon.toml", "ddpg.num_envs"),
    ] {
        let e = load(config, &[&format!("{key}=0")]);
        assert!(e.contains(key) && e.contains("expected >= 1"), "{key}: {e}");
    }
    let e = load("dqn_cartpole.toml", &["dqn.end_e=1.5"]);
    assert!(e.contains("dqn.end_e"), "{e}");
    let e = load("sac_quadcopter_planar.toml", &["sac.buffer_size=100000000000"]);
    assert!(e.contains("sac.buffer_size") && e.contains("available"), "{e}");
    // DQN needs discrete actions; SAC on pixels too.
    let e = load("dqn_cartpole.toml", &["env.env=\"quadcopter\"", "env.params.mode=\"planar\""]);
    assert!(e.contains("discrete") && e.contains("Box"), "{e}");
    let e = load("sac_pixel_lander.toml", &["env.params.action_mode=\"continuous\""]);
    assert!(e.contains("discrete"), "{e}");
    let e = load("ddpg_moon.toml", &["ddpg.buffer_size=100000000000"]);
    assert!(e.contains("ddpg.buffer_size") && e.contains("available"), "{e}");
    // TD3 and DDPG need a Box; DDPG has no target smoothing.
    for table in ["td3", "ddpg"] {
        let e = load(&format!("{table}_moon.toml"), &["env.params.action_mode=\"discrete\""]);
        assert!(e.contains(&format!("[{table}]")) && e.contains("Box") && e.contains("Discrete(12)"), "{e}");
    }
    let e = load("ddpg_moon.toml", &["ddpg.noise_clip=0.5"]);
    assert!(e.contains("ddpg.noise_clip") && e.contains("[td3]"), "{e}");
    let e = load("td3_moon.toml", &["td3.noise_clip=-1"]);
    assert!(e.contains("td3.noise_clip"), "{e}");
    // A shared torso needs pixels.
    let e = load("sac_cartpole_discrete.toml", &["sac.encoder=\"shared\""]);
    assert!(e.contains("sac.encoder") && e.contains("separate"), "{e}");
}

/// `env.obs = "pixels+state"` (the Atari write-up's hybrid: frames plus lives and heat): PPO
/// and DQN train on it, checkpoint and resume (DQN with its replay buffer, which keeps each
/// frame's scalars), evaluate, and the learners and keys that cannot take it say so, naming
/// the key.
#[test]
fn pixels_plus_state_trains_resumes_and_is_refused_where_it_does_not_apply() {
    let hybrid = ["env.obs=\"pixels+state\"", "env.params.max_episode_steps=200"];
    let ppo = [
        &hybrid[..],
        &["ppo.total_timesteps=768", "ppo.num_envs=4", "ppo.num_steps=64", "ppo.cnn=\"fine\"", "ppo.update_epochs=1"],
    ]
    .concat();
    let cfg = config("ppo_assault.toml", &ppo);
    let mut run = RunDir::create(Some(tmp("hybrid-ppo")), &cfg).unwrap();
    let sim = SimBackend::cpu();
    let mut a = open_trainer(&cfg, &run, &device(), &sim, false).unwrap();
    for _ in 0..2 {
        let m = a.iterate().unwrap();
        run.log(&m).unwrap();
    }
    save_checkpoint(a.as_ref(), &cfg, &run).unwrap();
    let mut b = open_trainer(&cfg, &run, &device(), &sim, true).unwrap();
    assert_eq!((b.iteration(), b.global_step()), (2, 512));
    let rows: Vec<f32> = (0..2 * (4 * 64 * 64 + 2)).map(|i| (i % 251) as f32).collect();
    let (pa, pb) = (a.policy().unwrap(), b.policy().unwrap());
    assert_eq!(
        pa.act(&rows, 2, Sampling::Mode).unwrap(),
        pb.act(&rows, 2, Sampling::Mode).unwrap(),
        "the weights came back"
    );
    train(b.as_mut(), &cfg, &mut run, |_| {}).unwrap();
    let report = evaluate(b.policy().unwrap().as_ref(), &cfg, &sim, 2, false).unwrap();
    assert!(report.episodes == 2 && report.mean_return.is_finite(), "{}", report.summary());
    std::fs::remove_dir_all(&run.path).ok();
    let dqn = [
        &hybrid[..],
        &[
            "env.env=\"assault\"",
            "dqn.total_timesteps=1200",
            "dqn.num_envs=4",
            "dqn.learning_starts=400",
            "dqn.buffer_size=2000",
            "dqn.cnn=\"fine\"",
            "run.checkpoint_every=2",
        ],
    ]
    .concat();
    let cfg = config("dqn_cartpole.toml", &dqn);
    let mut run = RunDir::create(Some(tmp("hybrid-dqn")), &cfg).unwrap();
    let mut t = open_trainer(&cfg, &run, &device(), &sim, false).unwrap();
    while t.global_step() < 800 {
        let m = t.iterate().unwrap();
        run.log(&m).unwrap();
    }
    save_checkpoint(t.as_ref(), &cfg, &run).unwrap();
    let mut r = open_trainer(&cfg, &run, &device(), &sim, true).unwrap();
    let said = r.prepare_training().unwrap();
    let held = format!("restored {} transitions", t.global_step());
    assert!(said.len() == 1 && said[0].contains(&held), "{said:?}");
    let (pt, pr) = (t.policy().unwrap(), r.policy().unwrap());
    assert_eq!(
        pt.act(&rows, 2, Sampling::Mode).unwrap(),
        pr.act(&rows, 2, Sampling::Mode).unwrap(),
        "the Q-network came back"
    );
    train(r.as_mut(), &cfg, &mut run, |_| {}).unwrap();
    assert_eq!(r.global_step(), 1200);
    std::fs::remove_dir_all(&run.path).ok();
    // Where it does not apply.
    let e = open_error(&config("ppo_assault.toml", &[&ppo[..], &["ppo.random_shift=4"]].concat()));
    assert!(e.contains("ppo.random_shift") && e.contains("pixels+state"), "{e}");
    let e = open_error(&config("dqn_cartpole.toml", &[&dqn[..], &["dqn.random_shift=4"]].concat()));
    assert!(e.contains("dqn.random_shift") && e.contains("pixels+state"), "{e}");
    let sac = [&hybrid[..], &["env.env=\"assault\"", "sac.num_envs=4"]].concat();
    let e = open_error(&config("sac_cartpole_discrete.toml", &sac));
    assert!(e.contains("env.obs") && e.contains("sac"), "{e}");
    let td3 = ["env.env=\"racecar\"", "env.obs=\"pixels+state\"", "env.params.action_mode=\"continuous\""];
    let e = open_error(&config("td3_moon.toml", &td3));
    assert!(e.contains("env.obs") && e.contains("td3"), "{e}");
    let e = open_error(&config("es_cartpole.toml", &["env.env=\"assault\"", "env.obs=\"pixels+state\""]));
    assert!(e.contains("pixels+state") && e.contains("state"), "{e}");
    let e = open_error(&config("ppo_cartpole.toml", &["env.obs=\"pixels+state\""]));
    assert!(e.contains("cartpole exposes no scalars"), "{e}");
}
