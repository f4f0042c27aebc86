//! Evolution strategies: the shipped configs reach their results (release-mode tests, CPU),
//! a generation's bookkeeping on the batch holds, runs resume exactly and refuse bad input.
#![cfg(feature = "learn")]

mod common;

use common::learn::{assert_resumes_exactly, config, device, load, open_error, tmp};

use gpugym::learn::config::TrainConfig;
use gpugym::learn::config::es::Fitness;
use gpugym::learn::es::{MlpShape, play_population};
use gpugym::learn::run::RunDir;
use gpugym::learn::{SimBackend, Trainer, evaluate, open_trainer, train};
use gpugym::{EnvConfig, sim::make_cpu};

fn train_config(cfg: &TrainConfig, name: &str, episodes: usize) -> gpugym::learn::EvalReport {
    let mut run = RunDir::create(Some(tmp(name)), cfg).unwrap();
    let sim = SimBackend::cpu();
    let mut t = open_trainer(cfg, &run, &device(), &sim, false).unwrap();
    let start = std::time::Instant::now();
    train(t.as_mut(), cfg, &mut run, |_| {}).unwrap();
    let report = evaluate(t.policy().unwrap().as_ref(), cfg, &sim, episodes, false).unwrap();
    eprintln!("{name}: {} decisions in {:.1} s, {}", t.global_step(), start.elapsed().as_secs_f64(), report.summary());
    std::fs::remove_dir_all(&run.path).ok();
    report
}

#[test]
fn openes_and_sep_cmaes_solve_cartpole_with_the_shipped_config() {
    let report = train_config(&config("es_cartpole.toml", &[]), "cartpole-openes", 100);
    assert!(report.mean_return >= 475.0, "{}", report.summary());
    let cfg = config("es_cartpole.toml", &["es.strategy=\"sep_cmaes\"", "es.sigma_init=0.5"]);
    let report = train_config(&cfg, "cartpole-sepcma", 100);
    assert!(report.mean_return >= 475.0, "{}", report.summary());
}

#[test]
fn openes_hits_the_moon_with_the_shipped_config() {
    let report = train_config(&config("es_moon.toml", &[]), "moon", 32);
    let hits = report.mean_metric.expect("moon has a metric");
    assert!(hits >= 8.0, "{}", report.summary());
}

#[test]
fn sep_cmaes_runs_the_dino_to_the_step_limit_with_the_shipped_config() {
    let report = train_config(&config("es_dino.toml", &[]), "dino", 100);
    assert!(report.full_length_rate >= 0.9, "{}", report.summary());
}

/// A generation on the batch: instance i plays member i / per until every instance finished
/// one episode; finished ones are held, so the decisions taken are the episodes' lengths.
#[test]
fn a_generation_plays_one_episode_per_instance() {
    let shape = MlpShape { widths: vec![4, 8, 2] };
    let d = shape.params();
    let (members, per) = (6, 3);
    let mut env = make_cpu(&EnvConfig::new("cartpole").unwrap(), members * per, 5).unwrap();
    // Member m's parameters: all m * 0.1 - 0.3 (some balance a while, some fall at once).
    let params: Vec<f32> = (0..members).flat_map(|m| vec![m as f32 * 0.1 - 0.3; d]).collect();
    let g = play_population(env.as_mut(), &shape, &params, per, Fitness::Return).unwrap();
    assert_eq!(g.fitness.len(), members);
    assert_eq!(g.decisions as f64, g.lengths.iter().sum::<f64>());
    for m in 0..members {
        let mean = g.returns[m * per..(m + 1) * per].iter().sum::<f64>() / per as f64;
        assert_eq!(g.fitness[m], mean);
    }
    // CartPole pays 1 per step: returns equal lengths, and every episode ended.
    assert_eq!(g.returns, g.lengths);
    assert!(g.lengths.iter().all(|&l| l >= 1.0));
    // The same population again (the batch resets to the same key): the same result.
    let again = play_population(env.as_mut(), &shape, &params, per, Fitness::Return).unwrap();
    assert_eq!(again.returns, g.returns);
    let e = play_population(env.as_mut(), &shape, &params[..d * 5], per, Fitness::Return).unwrap_err().to_string();
    assert!(e.contains("population"), "{e}");
}

#[test]
fn an_es_run_resumes_exactly() {
    for strategy in ["openes", "sep_cmaes"] {
        let set = format!("es.strategy=\"{strategy}\"");
        let cfg = config("es_cartpole.toml", &[&set, "es.generations=6"]);
        let (a, c) = assert_resumes_exactly(&cfg, &format!("resume-{strategy}"), 3);
        let obs = [0.01f32, -0.2, 0.03, 0.1];
        let act =
            |t: &dyn Trainer| t.policy().unwrap().act(&obs, 1, gpugym::learn::core::dist::Sampling::Mode).unwrap();
        assert_eq!(act(a.as_ref()), act(c.as_ref()));
    }
}

#[test]
fn es_configs_refuse_what_they_cannot_run() {
    let load = |sets: &[&str]| load("es_cartpole.toml", sets);
    for (set, want) in [
        ("es.population=63", "es.population"),
        ("es.population=2", "es.population"),
        ("es.generations=0", "es.generations"),
        ("es.sigma_init=-1", "es.sigma_init"),
        ("es.sigma_decay=1.5", "es.sigma_decay"),
        ("es.hidden=[0]", "es.hidden"),
        ("es.strategy=\"cma\"", "`cma`, expected `openes` or `sep_cmaes`"),
        ("es.popsize=10", "popsize"),
    ] {
        let e = load(&[set]).expect_err(set).to_string();
        assert!(e.contains(want), "{set}: {e}");
    }
    let run = open_error;
    let metric = load(&["es.fitness=\"metric\""]).unwrap();
    assert!(run(&metric).contains("es.fitness"), "cartpole has no metric");
    let pixels = load(&["env.obs=\"pixels\""]).unwrap();
    assert!(run(&pixels).contains("state observations"));
}

/// The population's episodes on the GPU backend (lavapipe in CI) are the CPU reference's:
/// the same lengths, returns within float tolerance. The networks run on the host for both.
#[test]
fn a_generation_on_the_gpu_backend_matches_the_cpu_reference() {
    let Some(ctx) = common::gpu_context() else { return };
    let shape = MlpShape { widths: vec![8, 8, 3] };
    let d = shape.params();
    let mut cfg = EnvConfig::new("moon").unwrap();
    cfg.set("max_episode_steps=120").unwrap();
    let members = 8;
    let params: Vec<f32> = (0..members * d).map(|k| ((k * 7919 % 200) as f32 / 100.0 - 1.0) * 0.5).collect();
    let mut cpu = make_cpu(&cfg, members * 2, 3).unwrap();
    let (mut gpu, _) = gpugym::sim::make(&cfg, members * 2, 3, gpugym::sim::Backend::Gpu, Some(ctx)).unwrap();
    let a = play_population(cpu.as_mut(), &shape, &params, 2, Fitness::Metric).unwrap();
    let b = play_population(gpu.as_mut(), &shape, &params, 2, Fitness::Metric).unwrap();
    assert_eq!(a.lengths, b.lengths);
    assert_eq!(a.decisions, b.decisions);
    assert_eq!(a.metrics, b.metrics);
    for (x, y) in a.returns.iter().zip(&b.returns) {
        assert!((x - y).abs() <= 1e-3 * (x.abs() + 1.0), "{x} vs {y}");
    }
}

/// An ES member as a padded network (what the device runs) computes its MLP: the same
/// outputs as `MlpShape::forward` within float tolerance, on the host.
#[test]
fn a_member_as_a_network_computes_its_mlp() {
    use gpugym::learn::population::network::Network;
    let shape = MlpShape { widths: vec![5, 7, 6, 3] };
    let d = shape.params();
    let p: Vec<f32> = (0..d).map(|k| ((k * 7919 % 200) as f32 / 100.0 - 1.0) * 0.8).collect();
    let x: Vec<f32> = (0..4 * 5).map(|k| (k as f32 * 0.37).sin() * 2.0).collect();
    let mut want = vec![0.0f32; 4 * 3];
    shape.forward(&p, &x, 4, &mut want);
    for squash in [false, true] {
        let net = Network::from_mlp(&shape, &p, squash);
        let mut got = vec![0.0f32; 4 * 3];
        net.forward(&x, 4, &mut got, &mut Vec::new());
        for (g, w) in got.iter().zip(&want) {
            let w = if squash { w.tanh() } else { *w };
            assert!((g - w).abs() <= 1e-5 * (1.0 + w.abs()), "squash {squash}: {g} vs {w}");
        }
    }
}

/// A generation with the members on the batch's GPU (lavapipe in CI), as padded networks
/// in the device kernel, plays the episodes the CPU reference plays.
#[test]
fn a_device_generation_plays_the_cpu_generation() {
    let Some(ctx) = common::gpu_context() else { return };
    use gpugym::learn::population::gpu::{DeviceNetworks, play_device};
    use gpugym::learn::population::network::Network;
    let shape = MlpShape { widths: vec![4, 8, 2] };
    let d = shape.params();
    let (members, per) = (16, 2);
    let params: Vec<f32> = (0..members * d).map(|k| ((k * 7919 % 200) as f32 / 100.0 - 1.0) * 0.9).collect();
    let env = EnvConfig::new("cartpole").unwrap();
    let mut cpu = make_cpu(&env, members * per, 8).unwrap();
    let (mut gpu, _) = gpugym::sim::make(&env, members * per, 8, gpugym::sim::Backend::Gpu, Some(ctx.clone())).unwrap();
    let a = play_population(cpu.as_mut(), &shape, &params, per, Fitness::Return).unwrap();
    let nets: Vec<Network> = params.chunks(d).map(|p| Network::from_mlp(&shape, p, false)).collect();
    let device = DeviceNetworks::new(ctx, &nets, per, gpu.action_space()).unwrap();
    let b = play_device(gpu.as_mut(), &device, Fitness::Return).unwrap();
    assert_eq!(a.lengths, b.lengths);
    assert!(a.lengths.iter().any(|&l| l > 40.0), "some members balance a while: {:?}", a.lengths);
    assert_eq!(a.fitness, b.fitness, "CartPole pays 1 a step: equal lengths, equal returns");
}
