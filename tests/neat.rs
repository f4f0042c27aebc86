//! NEAT: the shipped configs reach their results (release-mode tests, CPU), genomes follow
//! neat-python's rules (innovations, crossover, acyclic mutations, the network's
//! arithmetic), runs resume exactly, the GPU backend plays a generation as the CPU does, and
//! bad input is refused.
#![cfg(feature = "learn")]

mod common;

use common::learn::{assert_resumes_exactly, config, device, load, open_error, tmp};

use gpugym::learn::config::TrainConfig;
use gpugym::learn::config::neat::{Aggregation, NeatConfig, NodeActivation};
use gpugym::learn::neat::genome::{
    ConnGene, Genome, GenomeCtx, Innovations, NodeGene, creates_cycle, feed_forward_layers,
};
use gpugym::learn::population::network::Network;
use gpugym::learn::run::RunDir;
use gpugym::learn::{SimBackend, evaluate, open_trainer, train};
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::collections::BTreeMap;

fn train_config(cfg: &TrainConfig, name: &str, episodes: usize) -> (gpugym::learn::EvalReport, std::path::PathBuf) {
    let mut run = RunDir::create(Some(tmp(name)), cfg).unwrap();
    let sim = SimBackend::cpu();
    let mut t = open_trainer(cfg, &run, &device(), &sim, false).unwrap();
    let start = std::time::Instant::now();
    train(t.as_mut(), cfg, &mut run, |_| {}).unwrap();
    let report = evaluate(t.policy().unwrap().as_ref(), cfg, &sim, episodes, false).unwrap();
    eprintln!(
        "{name}: {} generations, {} decisions in {:.1} s, {}",
        t.iteration(),
        t.global_step(),
        start.elapsed().as_secs_f64(),
        report.summary()
    );
    (report, run.path.clone())
}

#[test]
fn neat_balances_cartpole_with_the_shipped_config() {
    let (report, dir) = train_config(&config("neat_cartpole.toml", &[]), "neat-cartpole", 100);
    assert!(report.mean_return >= 475.0, "{}", report.summary());
    // The best genome beside the checkpoint: its network drawn, its genes as JSON.
    let png = std::fs::read(dir.join("network.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let best: Genome = serde_json::from_slice(&std::fs::read(dir.join("best_genome.json")).unwrap()).unwrap();
    assert!(best.fitness.is_some_and(|f| f >= 475.0), "{:?}", best.fitness);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn neat_runs_the_dino_to_the_step_limit_with_the_shipped_config() {
    let (report, dir) = train_config(&config("neat_dino.toml", &[]), "neat-dino", 100);
    assert!(report.full_length_rate >= 0.9, "{}", report.summary());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn neat_drives_a_lap_of_the_racecar_track_with_the_write_ups_two_outputs() {
    // Rays in, (left, right) sigmoid outputs, steering right - left; every evaluation
    // episode (from the start gate) passes all 48 gates of the `train` track.
    let (report, dir) = train_config(&config("neat_racecar.toml", &[]), "neat-racecar", 16);
    assert_eq!(report.mean_metric, Some(48.0), "{}", report.summary());
    std::fs::remove_dir_all(&dir).ok();
}

fn knobs() -> (NeatConfig, gpugym::learn::config::neat::Resolved) {
    let c = NeatConfig::default();
    let r = c.resolve().unwrap();
    (c, r)
}

fn node(key: i64, activation: NodeActivation, bias: f64) -> NodeGene {
    NodeGene { key, bias, response: 1.0, activation, aggregation: Aggregation::Sum }
}

fn conn(input: i64, output: i64, innovation: u64, weight: f64) -> ConnGene {
    ConnGene { input, output, innovation, weight, enabled: true }
}

fn genome(key: u64, nodes: Vec<NodeGene>, conns: Vec<ConnGene>, fitness: f64) -> Genome {
    Genome {
        key,
        nodes: nodes.into_iter().map(|n| (n.key, n)).collect(),
        conns: conns.into_iter().map(|c| ((c.input, c.output), c)).collect(),
        fitness: Some(fitness),
    }
}

/// neat-python's feed-forward arithmetic: `act(bias + response * sum(w * x))`, sigmoid and
/// tanh with its 5x / 2.5x input scaling; a disabled connection does not count; an output
/// without a path reads its bias through its activation (a bias neuron).
#[test]
fn a_network_computes_what_neat_python_computes() {
    let (c, r) = knobs();
    let ctx = GenomeCtx::new(&c, &r, 2, 2);
    let mut g = genome(
        1,
        vec![
            node(0, NodeActivation::Tanh, 0.1),
            node(1, NodeActivation::Identity, -0.3),
            node(5, NodeActivation::Sigmoid, 0.2),
        ],
        vec![conn(-1, 5, 1, 0.5), conn(-2, 5, 2, -1.0), conn(5, 0, 3, 2.0), conn(-1, 0, 4, 1.0), conn(-2, 0, 5, 7.0)],
        0.0,
    );
    g.conns.get_mut(&(-2, 0)).unwrap().enabled = false;
    let net = Network::compile(&g, &ctx);
    let x = [0.3f32, -0.4, 1.0, 2.0];
    let mut y = [0.0f32; 4];
    net.forward(&x, 2, &mut y, &mut Vec::new());
    for (row, out) in x.chunks(2).zip(y.chunks(2)) {
        let (a, b) = (row[0] as f64, row[1] as f64);
        let h = 1.0 / (1.0 + (-5.0 * (0.2 + 0.5 * a - b)).exp());
        let o0 = (2.5 * (0.1 + 2.0 * h + a)).tanh();
        assert!((out[0] as f64 - o0).abs() < 1e-5, "{} vs {o0}", out[0]);
        assert!((out[1] as f64 + 0.3).abs() < 1e-6, "{}", out[1]);
    }
}

/// Crossover lines genes up by innovation: the child has the fitter parent's genes, each
/// matching one's weight from one parent or the other.
#[test]
fn crossover_aligns_genes_by_innovation_and_keeps_the_fitter_parents_structure() {
    let nodes = || vec![node(0, NodeActivation::Tanh, 0.0), node(3, NodeActivation::Tanh, 0.0)];
    let a = genome(
        1,
        nodes(),
        vec![conn(-1, 0, 1, 1.0), conn(-2, 0, 2, 1.0), conn(-1, 3, 7, 1.0), conn(3, 0, 8, 1.0)],
        10.0,
    );
    let b = genome(2, nodes(), vec![conn(-1, 0, 1, -1.0), conn(-2, 0, 2, -1.0), conn(-3, 0, 9, -1.0)], 5.0);
    let mut mixed = [0, 0];
    for seed in 0..200 {
        let mut rng = StdRng::seed_from_u64(seed);
        let child = Genome::crossover(3, &b, &a, &mut rng);
        let innovations: Vec<u64> = child.conns.values().map(|c| c.innovation).collect();
        assert_eq!(innovations.len(), 4);
        assert!(!innovations.contains(&9), "a disjoint gene of the less fit parent");
        for c in child.conns.values() {
            match c.innovation {
                1 | 2 => mixed[usize::from(c.weight > 0.0)] += 1,
                _ => assert_eq!(c.weight, 1.0),
            }
        }
    }
    assert!(mixed[0] > 100 && mixed[1] > 100, "matching genes from both parents: {mixed:?}");
}

/// The same split in one generation gets the same node and innovations; the next
/// generation's gets new ones.
#[test]
fn innovations_are_shared_within_a_generation() {
    let mut inn = Innovations::new(2);
    let first = inn.split(-1, 0);
    assert_eq!(inn.split(-1, 0), first);
    let c = inn.connection(-2, 1, 1);
    assert_eq!(inn.connection(-2, 1, 1), c);
    inn.reset_generation();
    let again = inn.split(-1, 0);
    assert_ne!(again.0, first.0);
    assert!(again.1 > c && again.2 > again.1);
    // A checkpoint's history reads back into the same lookups.
    let mut back: Innovations = serde_json::from_str(&serde_json::to_string(&inn).unwrap()).unwrap();
    back.reindex();
    assert_eq!(back.split(-1, 0), again);
}

/// Many rounds of structural mutation never close a cycle: every network has an evaluation
/// order in which each enabled connection runs forward.
#[test]
fn mutations_keep_networks_feed_forward() {
    let mut c = NeatConfig {
        node_add_prob: 0.5,
        conn_add_prob: 0.9,
        conn_delete_prob: 0.1,
        node_delete_prob: 0.05,
        ..NeatConfig::default()
    };
    c.initial_connection = "partial_direct 0.5".into();
    let r = c.resolve().unwrap();
    let ctx = GenomeCtx::new(&c, &r, 4, 3);
    let mut inn = Innovations::new(3);
    let mut rng = StdRng::seed_from_u64(7);
    let mut grown = 0;
    for key in 0..20 {
        let mut g = Genome::new(key, &ctx, &mut inn, &mut rng);
        for _ in 0..60 {
            g.mutate(&ctx, &mut inn, &mut rng);
            let enabled: Vec<(i64, i64)> =
                g.conns.values().filter(|x| x.enabled).map(|x| (x.input, x.output)).collect();
            let all: Vec<(i64, i64)> = g.conns.keys().copied().collect();
            for (k, &e) in all.iter().enumerate() {
                let rest: Vec<(i64, i64)> = all.iter().enumerate().filter(|(j, _)| *j != k).map(|(_, &x)| x).collect();
                assert!(!creates_cycle(&rest, e), "genome {key}: connection {e:?} closes a cycle");
            }
            let layers = feed_forward_layers(&ctx.inputs, &ctx.outputs, &enabled);
            let layer_of: BTreeMap<i64, usize> =
                layers.iter().enumerate().flat_map(|(l, ns)| ns.iter().map(move |&n| (n, l))).collect();
            for (a, b) in &enabled {
                if let (Some(la), Some(lb)) = (layer_of.get(a), layer_of.get(b)) {
                    assert!(la < lb, "{a} (layer {la}) feeds {b} (layer {lb})");
                }
            }
            assert!(g.conns.keys().all(|(i, o)| (*i < 0 || g.nodes.contains_key(i)) && g.nodes.contains_key(o)));
        }
        grown += usize::from(g.nodes.len() > 3);
        if key == 19 {
            // A grown genome draws: hidden nodes between the inputs and the outputs.
            let path = tmp("neat-draw").with_extension("png");
            gpugym::learn::neat::draw::draw_network(&g, &ctx, "grown", &path).unwrap();
            assert_eq!(&std::fs::read(&path).unwrap()[1..4], b"PNG");
            if std::env::var("GPUGYM_KEEP_DRAWING").is_err() {
                std::fs::remove_file(&path).ok();
            }
        }
    }
    assert!(grown > 10, "add-node mutations ran: {grown} of 20 genomes grew");
}

#[test]
fn a_neat_run_resumes_exactly() {
    let cfg =
        config("neat_cartpole.toml", &["neat.generations=6", "neat.no_fitness_termination=true", "neat.pop_size=60"]);
    let (a, c) = assert_resumes_exactly(&cfg, "neat-resume", 3);
    assert_eq!(a.save().unwrap().state, c.save().unwrap().state, "the same population, species and history");
}

#[test]
fn neat_configs_refuse_what_they_cannot_run() {
    let load = |sets: &[&str]| load("neat_cartpole.toml", sets);
    for (set, want) in [
        ("neat.pop_size=1", "neat.pop_size"),
        ("neat.generations=0", "neat.generations"),
        ("neat.feed_forward=false", "neat.feed_forward"),
        ("neat.initial_connection=\"partial_direct\"", "neat.initial_connection"),
        ("neat.initial_connection=\"fully\"", "neat.initial_connection"),
        ("neat.activation_options=\"tanh swish\"", "neat.activation_options"),
        ("neat.activation_default=\"relu\"", "neat.activation_default"),
        ("neat.weight_mutate_rate=1.5", "neat.weight_mutate_rate"),
        ("neat.bias_max_value=-40", "neat.bias_max_value"),
        ("neat.weight_init_type=\"cauchy\"", "neat.weight_init_type"),
        ("neat.species_fitness_func=\"sum\"", "neat.species_fitness_func"),
        ("neat.compatibility_excess_coefficient=\"often\"", "neat.compatibility_excess_coefficient"),
        ("neat.elitism=300", "neat.elitism"),
        ("neat.popsize=10", "popsize"),
    ] {
        let e = load(&[set]).expect_err(set).to_string();
        assert!(e.contains(want), "{set}: {e}");
    }
    let run = open_error;
    assert!(run(&load(&["neat.num_inputs=5"]).unwrap()).contains("neat.num_inputs"));
    assert!(run(&load(&["neat.num_outputs=1"]).unwrap()).contains("neat.num_outputs"));
    assert!(run(&load(&["neat.fitness=\"metric\""]).unwrap()).contains("neat.fitness"));
    assert!(run(&load(&["env.obs=\"pixels\""]).unwrap()).contains("state observations"));
}

/// A generation on the GPU backend (lavapipe in CI) plays as the CPU reference does: the
/// same episode lengths and metrics, returns within float tolerance.
#[test]
fn a_neat_generation_on_the_gpu_backend_matches_the_cpu_reference() {
    let Some(ctx) = common::gpu_context() else { return };
    let mut cfg = config("neat_cartpole.toml", &["neat.pop_size=12", "neat.episodes_per_genome=2"]);
    cfg.env = gpugym::EnvConfig::new("moon").unwrap();
    cfg.env.set("max_episode_steps=120").unwrap();
    let dir = tmp("neat-gpu");
    let run = RunDir::create(Some(dir.clone()), &cfg).unwrap();
    let gpu = SimBackend { backend: gpugym::sim::Backend::Gpu, ctx: Some(ctx) };
    let mut a = open_trainer(&cfg, &run, &device(), &SimBackend::cpu(), false).unwrap();
    let mut b = open_trainer(&cfg, &run, &device(), &gpu, false).unwrap();
    let (ma, mb) = (a.iterate().unwrap(), b.iterate().unwrap());
    for k in ["charts/episodic_length", "charts/episodic_metric"] {
        assert_eq!(ma.get(k), mb.get(k), "{k}");
    }
    let (x, y) = (ma.get("charts/episodic_return").unwrap(), mb.get("charts/episodic_return").unwrap());
    assert!((x - y).abs() <= 1e-3 * (x.abs() + 1.0), "{x} vs {y}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A neat-python config file reads into the `[neat]` table the shipped TOML spells out.
#[test]
fn a_neat_python_config_file_carries_over() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/neat_python_cartpole.cfg"))
        .unwrap();
    let mut from_file = NeatConfig::from_neat_python(&text).unwrap();
    let gpugym::learn::config::AlgoConfig::Neat(shipped) = config("neat_cartpole.toml", &[]).algo else {
        panic!("a [neat] config")
    };
    (from_file.generations, from_file.episodes_per_genome) = (shipped.generations, shipped.episodes_per_genome);
    // The file states the pins; the shipped config takes them from the env.
    assert_eq!((from_file.num_inputs, from_file.num_outputs), (Some(4), Some(2)));
    (from_file.num_inputs, from_file.num_outputs) = (None, None);
    assert_eq!(&from_file, shipped.as_ref());
    for (edit, want) in [
        (("feed_forward            = True", "feed_forward = maybe"), "feed_forward = maybe"),
        (("[DefaultSpeciesSet]", "[DefaultSpecies]"), "[DefaultSpecies]"),
        (("max_stagnation       = 20", "max_stagnation = 20\ntarget_num_species = 5"), "target_num_species"),
        (("pop_size              = 250", "pop_size = many"), "pop_size"),
        (("activation_options      = sigmoid", "activation_options = sigmoid swish"), "neat.activation_options"),
    ] {
        let e = NeatConfig::from_neat_python(&text.replace(edit.0, edit.1)).unwrap_err().to_string();
        assert!(e.contains(want), "{}: {e}", edit.1);
    }
}

/// A population of grown genomes with every activation and aggregation, as networks.
fn grown_networks(count: usize, inputs: usize, outputs: usize) -> Vec<Network> {
    let mut c = NeatConfig {
        node_add_prob: 0.5,
        conn_add_prob: 0.9,
        activation_mutate_rate: 0.3,
        aggregation_mutate_rate: 0.3,
        ..NeatConfig::default()
    };
    c.activation_options =
        gpugym::learn::config::neat::Options::Words("sigmoid tanh relu identity clamped gauss sin abs".into());
    c.aggregation_options = gpugym::learn::config::neat::Options::Words("sum product max min maxabs mean".into());
    let r = c.resolve().unwrap();
    let ctx = GenomeCtx::new(&c, &r, inputs, outputs);
    let mut inn = Innovations::new(outputs);
    let mut rng = StdRng::seed_from_u64(11);
    (0..count as u64)
        .map(|key| {
            let mut g = Genome::new(key, &ctx, &mut inn, &mut rng);
            for _ in 0..key % 30 {
                g.mutate(&ctx, &mut inn, &mut rng);
            }
            Network::compile(&g, &ctx)
        })
        .collect()
}

/// The device kernel's shader parses and validates (naga, no GPU needed).
#[test]
fn the_network_shader_validates() {
    let module = naga::front::wgsl::parse_str(gpugym::shaders::NEAT_NETWORK).unwrap();
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
        .validate(&module)
        .unwrap();
}

/// The padded genomes on the device (lavapipe in CI) compute what the host networks
/// compute, row for row, within float tolerance (the device's exp / tanh / sin are not the
/// host's to the last bit).
#[test]
fn device_networks_compute_what_the_host_networks_compute() {
    let Some(ctx) = common::gpu_context() else { return };
    let (members, per, ni, no) = (40, 3, 5, 3);
    let nets = grown_networks(members, ni, no);
    assert!(nets.iter().any(|n| n.nodes.len() > no + 2), "some networks grew hidden nodes");
    let mut rng = StdRng::seed_from_u64(5);
    use rand::RngExt;
    let obs: Vec<f32> = (0..members * per * ni).map(|_| rng.random_range(-2.0f32..2.0)).collect();
    let space = gpugym::ActionSpace::Discrete(no as u32);
    let device = gpugym::learn::population::gpu::DeviceNetworks::new(ctx, &nets, per, &space).unwrap();
    let got = device.forward(&obs).unwrap();
    let mut want = vec![0.0f32; members * per * no];
    for (m, net) in nets.iter().enumerate() {
        let rows = m * per..(m + 1) * per;
        net.forward(
            &obs[rows.start * ni..rows.end * ni],
            per,
            &mut want[rows.start * no..rows.end * no],
            &mut Vec::new(),
        );
    }
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!((g - w).abs() <= 1e-4 * (1.0 + w.abs()), "row {} output {}: device {g}, host {w}", k / no, k % no);
    }
    assert!(device.forward(&obs[..ni * 7]).is_err(), "rows that no genome plays are refused");
}

/// The act kernel writes the actions the host's `to_actions` would (argmax; a box from
/// clamped outputs), and marks held rows so the batch leaves them.
#[test]
fn device_actions_are_the_host_actions() {
    let Some(ctx) = common::gpu_context() else { return };
    use gpugym::learn::population::{BoxOutput, to_actions};
    use rand::RngExt;
    let (members, per, ni, no) = (24, 2, 4, 3);
    let nets = grown_networks(members, ni, no);
    let mut rng = StdRng::seed_from_u64(9);
    let obs: Vec<f32> = (0..members * per * ni).map(|_| rng.random_range(-2.0f32..2.0)).collect();
    let rows = members * per;
    let done: Vec<u8> = (0..rows).map(|r| u8::from(r % 5 == 0)).collect();
    for space in [
        gpugym::ActionSpace::Discrete(no as u32),
        gpugym::ActionSpace::Box { low: vec![-2.0, 0.0, -1.0], high: vec![2.0, 1.0, 3.0] },
    ] {
        let device = gpugym::learn::population::gpu::DeviceNetworks::new(ctx.clone(), &nets, per, &space).unwrap();
        let obs_buf = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: (obs.len() * 4) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.queue.write_buffer(&obs_buf, 0, bytemuck::cast_slice(&obs));
        device.set_done(&done);
        device.act_into(&obs_buf).unwrap();
        let got = device.read_actions().unwrap();
        let y = device.forward(&obs).unwrap();
        let dim = space.dim();
        let mut want = vec![0.0f32; rows * dim];
        to_actions(&space, &y, &mut want, BoxOutput::Clamp);
        for r in 0..rows {
            let (g, w) = (&got[r * dim..(r + 1) * dim], &want[r * dim..(r + 1) * dim]);
            if done[r] != 0 {
                assert_eq!(g[0].to_bits(), gpugym::sim::HOLD, "row {r} is held");
            } else {
                for (a, b) in g.iter().zip(w) {
                    assert!((a - b).abs() <= 1e-5, "{space:?} row {r}: device {g:?}, host {w:?}");
                }
            }
        }
    }
}

/// A generation with the networks on the batch's GPU (lavapipe in CI) plays the episodes
/// the CPU reference plays: the same lengths, instance for instance.
#[test]
fn a_device_generation_plays_the_cpu_generation() {
    let Some(ctx) = common::gpu_context() else { return };
    let (members, per) = (30, 2);
    let nets = grown_networks(members, 4, 2);
    let env = gpugym::EnvConfig::new("cartpole").unwrap();
    let mut cpu = gpugym::sim::make_cpu(&env, members * per, 4).unwrap();
    let (mut gpu, _) = gpugym::sim::make(&env, members * per, 4, gpugym::sim::Backend::Gpu, Some(ctx.clone())).unwrap();
    use gpugym::learn::population::{Fitness, play};
    let a =
        play(cpu.as_mut(), &gpugym::learn::population::network::Networks(nets.clone()), per, Fitness::Return).unwrap();
    let device = gpugym::learn::population::gpu::DeviceNetworks::new(ctx, &nets, per, gpu.action_space()).unwrap();
    let b = gpugym::learn::population::gpu::play_device(gpu.as_mut(), &device, Fitness::Return).unwrap();
    assert_eq!(a.lengths, b.lengths);
    assert_eq!(a.decisions, b.decisions);
    assert!(
        a.lengths.iter().any(|&l| l > 2.0 * gpugym::learn::population::gpu::STEPS_PER_CHUNK as f64),
        "episodes span chunks"
    );
    for (x, y) in a.fitness.iter().zip(&b.fitness) {
        assert!((x - y).abs() <= 1e-3 * (x.abs() + 1.0), "{x} vs {y}");
    }
}
