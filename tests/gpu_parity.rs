//! The GPU path against the CPU reference, on any adapter (Mesa's lavapipe in CI).
//!
//! For every env variant: (1) one-step parity from many reachable states: the CPU batch is
//! driven to diverse states, those states (and their step counts and RNG keys) are copied
//! into the GPU batch, both take one step with the same actions, and every output is
//! compared field by field (gymnax's habit: no error can compound); (2) whole rollouts from
//! the same reset with one fixed action sequence agree on every termination and truncation
//! step; (3) frames agree pixel for pixel.
//!
//! Floats: states and observations within |gpu - cpu| <= 1e-5 |cpu| + 1e-6, rewards within
//! 1e-5 (|cpu| + 1) (a reward is a sum of differences of distances: its error scales with
//! its terms, not its value). Both sides run the same polynomials (`src/math.rs`); only fused
//! multiply-adds and the device's division and square-root rounding differ. Flags, counters
//! and pixels: exact.
//!
//! The rigid-body env (`lunar_lander`) gets a wider float tolerance, [`PHYSICS`]: its step
//! runs 180 velocity and 60 position iterations over contacts and joints, which amplify the
//! few-ulp differences of the GPU (its own `sin` / `cos`, fused multiply-adds, f32 where
//! Gymnasium computes the engines, observation and shaping in f64) to 1e-4; the CPU moves as
//! much when two velocities of its own state move by one ulp (docs/PHYSICS.md has both
//! measurements). Its reward is a difference of shaping potentials of up to ~300 (an ulp of
//! which is 3e-5), so it is held to 2e-4 |r| + 1e-3. Its counters, contact slots, flags and episode ends stay
//! exact, and its frames are compared drawn from the same states (a rollout's worlds part by
//! 1e-6 within steps, enough to move an edge pixel).
//!
//! Without any adapter the tests print why and pass; with `GPUGYM_REQUIRE_GPU=1` (set by
//! `.ci/run`) a missing adapter fails them.

mod common;

use gpugym::envs::Env;
use gpugym::sim::gpu::words::{WordKind, to_words};
use gpugym::sim::gpu::{GpuContext, GpuVecEnv};
use gpugym::sim::{BatchConfig, CpuVecEnv, VecEnv};
use gpugym::{EnvConfig, ObsMode};
use rand::SeedableRng;
use std::sync::Arc;

fn config(env: &str, sets: &[&str], obs: ObsMode) -> EnvConfig {
    let mut c = EnvConfig::new(env).unwrap();
    for s in sets {
        c.set(s).unwrap();
    }
    c.obs = Some(obs);
    c
}

/// How close the GPU's floats must come to the CPU's: `rel |cpu| + abs` for states and
/// observations, `rel (|cpu| + reward_scale)` for rewards.
#[derive(Clone, Copy)]
struct Tol {
    rel: f32,
    abs: f32,
    reward_scale: f32,
}

const EXACT_MATH: Tol = Tol { rel: 1e-5, abs: 1e-6, reward_scale: 1.0 };
/// The rigid-body env's (see the module docs).
const PHYSICS: Tol = Tol { rel: 2e-4, abs: 2e-4, reward_scale: 5.0 };

fn tol(env: &str) -> Tol {
    if env == "lunar_lander" { PHYSICS } else { EXACT_MATH }
}

fn close_with(t: Tol, gpu: f32, cpu: f32) -> bool {
    (gpu - cpu).abs() <= t.rel * cpu.abs() + t.abs || (gpu.is_nan() && cpu.is_nan())
}

fn close(gpu: f32, cpu: f32) -> bool {
    close_with(EXACT_MATH, gpu, cpu)
}

fn close_reward(t: Tol, gpu: f32, cpu: f32) -> bool {
    (gpu - cpu).abs() <= t.rel * (cpu.abs() + t.reward_scale)
}

/// Compare two states word by word: floats within tolerance, integers exactly.
fn same_state<S: serde::Serialize>(t: Tol, gpu: &S, cpu: &S) -> Result<(), String> {
    let (g, c) = (to_words(gpu).unwrap(), to_words(cpu).unwrap());
    for (a, b) in g.iter().zip(&c) {
        let ok = match b.kind {
            WordKind::F32 => close_with(t, f32::from_bits(a.bits), f32::from_bits(b.bits)),
            WordKind::U32 | WordKind::I32 => a.bits == b.bits,
        };
        if !ok {
            let show = |w: &gpugym::sim::gpu::words::Word| match w.kind {
                WordKind::F32 => format!("{}", f32::from_bits(w.bits)),
                WordKind::U32 => format!("{}", w.bits),
                WordKind::I32 => format!("{}", w.bits as i32),
            };
            return Err(format!("field {}: gpu {} cpu {}", b.name, show(a), show(b)));
        }
    }
    Ok(())
}

fn actions(env: &dyn VecEnv, rng: &mut rand::rngs::StdRng) -> Vec<f32> {
    let mut a = vec![0.0; env.num_envs() * env.action_space().dim()];
    env.action_space().sample(rng, &mut a);
    a
}

/// The CPU and the GPU batch of `n` instances of `cfg`, from the same seed.
fn batches<E: Env>(
    ctx: &Arc<GpuContext>,
    cfg: &EnvConfig,
    n: usize,
    seed: u32,
    obs: ObsMode,
) -> (CpuVecEnv<E>, GpuVecEnv<E>) {
    let p = cfg.params::<E>().unwrap();
    let batch = BatchConfig { num_envs: n, seed, obs, action_repeat: cfg.action_repeat() };
    let cpu = CpuVecEnv::<E>::new(&cfg.env, p.clone(), batch).unwrap();
    let gpu = GpuVecEnv::<E>::new(ctx.clone(), &cfg.env, p, batch).unwrap();
    (cpu, gpu)
}

/// Whether a GPU step that missed the tolerance is still a step the CPU itself takes: the
/// CPU steps the instance's state with every float moved by up to 2 ulps (200 draws), and
/// each float of the GPU's state, reward and observation must lie within the range those
/// steps span, widened by `t`. Integers must equal the CPU's. A contact solver's branch (which
/// block-solver case, whether a limit holds) can flip on an ulp, and then the flipped step is
/// one of the CPU's own (docs/PHYSICS.md).
#[allow(clippy::too_many_arguments)]
fn in_cpu_envelope<E: Env>(
    p: &E::Params,
    before: &E::State,
    key: u32,
    stream: u32,
    action: &[f32],
    gpu: (&E::State, f32, &[f32]),
    cpu: &E::State,
    t: Tol,
) -> Result<(), String> {
    use bytemuck::{bytes_of, bytes_of_mut};
    use rand::RngExt;
    let kinds: Vec<WordKind> = to_words(before).unwrap().iter().map(|w| w.kind).collect();
    let words = |s: &E::State| -> Vec<u32> { bytemuck::cast_slice::<u8, u32>(bytes_of(s)).to_vec() };
    let mut rng = rand::rngs::StdRng::seed_from_u64(17);
    let od = gpu.2.len();
    let (mut lo, mut hi) = (vec![f32::MAX; kinds.len() + 1 + od], vec![f32::MIN; kinds.len() + 1 + od]);
    for draw in 0..=200 {
        let mut s = *before;
        if draw > 0 {
            let ws: &mut [u32] = bytemuck::cast_slice_mut(bytes_of_mut(&mut s));
            for (w, k) in ws.iter_mut().zip(&kinds) {
                if *k == WordKind::F32 && *w & 0x7fff_ffff != 0 {
                    *w = (*w as i32).wrapping_add(rng.random_range(-2..=2)) as u32;
                }
            }
        }
        let out = E::step(&mut s, action, &mut gpugym::rng::Rng::new(key, stream), p);
        let mut obs = vec![0.0f32; od];
        E::observe(&s, p, &mut obs);
        let floats = words(&s).into_iter().map(f32::from_bits).chain([out.reward]).chain(obs);
        for (j, v) in floats.enumerate() {
            (lo[j], hi[j]) = (lo[j].min(v), hi[j].max(v));
        }
    }
    let names: Vec<String> = to_words(before).unwrap().into_iter().map(|w| w.name).collect();
    let g = words(gpu.0).into_iter().map(f32::from_bits).chain([gpu.1]).chain(gpu.2.iter().copied());
    let c = words(cpu);
    for (j, v) in g.enumerate() {
        let name = names
            .get(j)
            .cloned()
            .unwrap_or_else(|| if j == kinds.len() { "reward".into() } else { format!("obs {}", j - kinds.len() - 1) });
        if j < kinds.len() && kinds[j] != WordKind::F32 {
            if v.to_bits() != c[j] {
                return Err(format!("{name}: gpu {} cpu {}", v.to_bits(), c[j]));
            }
            continue;
        }
        let slack = |x: f32| t.rel * x.abs() + t.abs;
        if !(v >= lo[j] - slack(lo[j]) && v <= hi[j] + slack(hi[j])) {
            return Err(format!("{name}: gpu {v} outside the CPU's {} .. {}", lo[j], hi[j]));
        }
    }
    Ok(())
}

/// (1) One step from the CPU's states, compared field by field, over several rounds.
fn one_step_parity<E: Env>(ctx: &Arc<GpuContext>, cfg: &EnvConfig, label: &str) {
    let n = 2048;
    let t = tol(E::NAME);
    let (mut cpu, mut gpu) = batches::<E>(ctx, cfg, n, 5, ObsMode::State);
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let (mut compared, mut done, mut flipped) = (0usize, 0usize, 0usize);
    let ad = cpu.action_space().dim();
    for round in 0..6 {
        // Drive the CPU batch to new states (random actions, some episodes end and restart).
        for _ in 0..[0, 1, 7, 30, 60, 120][round] {
            let a = actions(&cpu, &mut rng);
            cpu.step(&a).unwrap();
        }
        gpu.upload_states(cpu.states(), cpu.meta()).unwrap();
        let (before, before_meta) = (cpu.states().to_vec(), cpu.meta().to_vec());
        let a = actions(&cpu, &mut rng);
        cpu.step(&a).unwrap();
        gpu.step(&a).unwrap();
        let (gs, gm) = gpu.download_states().unwrap();
        let od = cpu.obs_dim();
        for i in 0..n {
            // The physics env: a step outside the tolerance that lies within the CPU's own
            // envelope (an episode that goes on, one physics step per step).
            let ended = cpu.terminated()[i] != 0 || cpu.truncated()[i] != 0;
            if t.abs > EXACT_MATH.abs && !ended && gpu.terminated()[i] == 0 && cfg.action_repeat() == 1 {
                let plain = close_reward(t, gpu.rewards()[i], cpu.rewards()[i])
                    && same_state(t, &gs[i], &cpu.states()[i]).is_ok()
                    && (0..od).all(|j| close_with(t, gpu.obs()[i * od + j], cpu.obs()[i * od + j]));
                if !plain {
                    let m = before_meta[i];
                    let key = gpugym::rng::episode_key(5, i as u32, m.episode);
                    let gpu_out = (&gs[i], gpu.rewards()[i], &gpu.obs()[i * od..(i + 1) * od]);
                    in_cpu_envelope::<E>(
                        &cfg.params::<E>().unwrap(),
                        &before[i],
                        key,
                        m.t + 1,
                        &a[i * ad..(i + 1) * ad],
                        gpu_out,
                        &cpu.states()[i],
                        t,
                    )
                    .unwrap_or_else(|e| panic!("{label} round {round} instance {i}: {e}"));
                    flipped += 1;
                    compared += 1;
                    continue;
                }
            }
            let ctx = |what: &str, e: String| format!("{label} round {round} instance {i} {what}: {e}");
            assert_eq!(
                gpu.terminated()[i],
                cpu.terminated()[i],
                "{}",
                ctx("terminated", format!("cpu state {:?}", cpu.final_states()[i]))
            );
            assert_eq!(gpu.truncated()[i], cpu.truncated()[i], "{label} instance {i} truncated");
            assert!(
                close_reward(t, gpu.rewards()[i], cpu.rewards()[i]),
                "{}",
                ctx("reward", format!("gpu {} cpu {}", gpu.rewards()[i], cpu.rewards()[i]))
            );
            same_state(t, &gs[i], &cpu.states()[i]).unwrap_or_else(|e| panic!("{}", ctx("state", e)));
            assert_eq!((gm[i].episode, gm[i].t), (cpu.meta()[i].episode, cpu.meta()[i].t), "{label} instance {i} meta");
            assert!(close_reward(t, gm[i].ep_return, cpu.meta()[i].ep_return));
            for j in 0..od {
                let (g, c) = (gpu.obs()[i * od + j], cpu.obs()[i * od + j]);
                assert!(close_with(t, g, c), "{}", ctx("obs", format!("component {j}: gpu {g} cpu {c}")));
            }
            if cpu.terminated()[i] != 0 || cpu.truncated()[i] != 0 {
                done += 1;
                same_state(t, &gpu.final_states()[i], &cpu.final_states()[i])
                    .unwrap_or_else(|e| panic!("{}", ctx("final state", e)));
                for (j, (g, c)) in gpu.final_obs(i).iter().zip(cpu.final_obs(i)).enumerate() {
                    assert!(close_with(t, *g, *c), "{}", ctx("final obs", format!("component {j}: gpu {g} cpu {c}")));
                }
            }
            compared += 1;
        }
        let (gs, cs) = (gpu.episodes(), cpu.episodes());
        assert_eq!(gs.len(), cs.len(), "{label}: episode stats");
        for (g, c) in gs.iter().zip(&cs) {
            assert_eq!(
                (g.env_index, g.length, g.metric, g.terminated, g.truncated),
                (c.env_index, c.length, c.metric, c.terminated, c.truncated)
            );
        }
    }
    let envelope = if t.abs > EXACT_MATH.abs {
        format!("; {flipped} outside the tolerance, within the CPU's 2-ulp envelope")
    } else {
        String::new()
    };
    eprintln!("{label}: {compared} one-step transitions agree ({done} ended an episode{envelope})");
}

/// (2) Rollouts from the same reset with one fixed action sequence.
fn rollout_parity<E: Env>(ctx: &Arc<GpuContext>, cfg: &EnvConfig, label: &str) {
    let n = 256;
    let (mut cpu, mut gpu) = batches::<E>(ctx, cfg, n, 9, ObsMode::State);
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let mut ends = 0;
    for t in 0..300 {
        let a = actions(&cpu, &mut rng);
        cpu.step(&a).unwrap();
        gpu.step(&a).unwrap();
        for i in 0..n {
            assert_eq!(
                (gpu.terminated()[i], gpu.truncated()[i]),
                (cpu.terminated()[i], cpu.truncated()[i]),
                "{label}: instance {i} at step {t}"
            );
            ends += (cpu.terminated()[i] | cpu.truncated()[i]) as usize;
        }
    }
    eprintln!("{label}: 300-step rollouts of {n} instances agree on all {ends} episode ends");
}

/// (3) Frames: a pixel-mode rollout from the same reset; every observation stack and every
/// final stack agrees pixel for pixel; in `pixels+state` mode the scalars beside them too.
fn frame_parity<E: Env>(ctx: &Arc<GpuContext>, cfg: &EnvConfig, label: &str) {
    let n = 64;
    let (mut cpu, mut gpu) = batches::<E>(ctx, cfg, n, 2, cfg.obs_mode());
    assert_eq!(gpu.scalar_dim(), cpu.scalar_dim(), "{label}");
    let k = cpu.scalar_dim();
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    let (mut cp, mut gp) = (vec![0u8; n * 4 * 4096], vec![0u8; n * 4 * 4096]);
    let (mut cf, mut gf) = (vec![0u8; 4 * 4096], vec![0u8; 4 * 4096]);
    let mut lit = 0usize;
    let od = cpu.obs_dim();
    let (mut cs, mut gs) = (vec![0.0f32; n * od], vec![0.0f32; n * od]);
    for t in 0..40 {
        cpu.pixels_into(&mut cp).unwrap();
        gpu.pixels_into(&mut gp).unwrap();
        let bad = cp.iter().zip(&gp).filter(|(a, b)| a != b).count();
        assert_eq!(bad, 0, "{label}: {bad} pixels differ at step {t}");
        // The state observations of a pixel batch agree too, over the first steps (later the
        // states part by float rounding, as in the rollout above, while frames stay equal).
        if t < 3 {
            cpu.state_obs_into(&mut cs).unwrap();
            gpu.state_obs_into(&mut gs).unwrap();
            let far = cs.iter().zip(&gs).position(|(c, g)| !close(*g, *c));
            assert!(far.is_none(), "{label}: state observation {far:?} differs at step {t}");
        }
        lit += cp.iter().filter(|&&v| v != 0).count();
        assert_eq!(cpu.obs().len(), n * k, "{label}");
        let far = cpu.obs().iter().zip(gpu.obs()).position(|(c, g)| !close(*g, *c));
        assert!(far.is_none() && gpu.obs().len() == n * k, "{label}: scalar {far:?} differs at step {t}");
        for i in 0..n {
            if cpu.terminated()[i] != 0 || cpu.truncated()[i] != 0 {
                cpu.final_pixels_into(i, &mut cf).unwrap();
                gpu.final_pixels_into(i, &mut gf).unwrap();
                assert!(cf == gf, "{label}: final stack of instance {i} differs at step {t}");
                let (c, g) = (cpu.final_obs(i), gpu.final_obs(i));
                assert!(
                    c.len() == k && c.iter().zip(g).all(|(c, g)| close(*g, *c)),
                    "{label}: final scalars {c:?} vs {g:?}"
                );
            }
        }
        let a = actions(&cpu, &mut rng);
        cpu.step(&a).unwrap();
        gpu.step(&a).unwrap();
    }
    assert!(lit > 0, "{label}: nothing was drawn");
    eprintln!("{label}: 40 steps of {n} frame stacks agree pixel for pixel");
}

/// (3') Frames drawn from the same states: each step the CPU's states go to the GPU, which
/// draws them into its ring heads; every instance's newest frame agrees pixel for pixel.
fn same_state_frame_parity<E: Env>(ctx: &Arc<GpuContext>, cfg: &EnvConfig, label: &str) {
    let n = 64;
    let (mut cpu, mut gpu) = batches::<E>(ctx, cfg, n, 2, ObsMode::Pixels);
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    let (mut cp, mut gp) = (vec![0u8; n * 4 * 4096], vec![0u8; n * 4 * 4096]);
    let mut lit = 0usize;
    for t in 0..60 {
        gpu.upload_states(cpu.states(), cpu.meta()).unwrap();
        gpu.draw_heads().unwrap();
        cpu.pixels_into(&mut cp).unwrap();
        gpu.pixels_into(&mut gp).unwrap();
        for i in 0..n {
            let newest = (i * 4 + 3) * 4096..(i * 4 + 4) * 4096;
            let bad = cp[newest.clone()].iter().zip(&gp[newest.clone()]).filter(|(a, b)| a != b).count();
            assert_eq!(bad, 0, "{label}: {bad} pixels of instance {i} differ at step {t}");
            lit += cp[newest].iter().filter(|&&v| v == 255).count();
        }
        let a = actions(&cpu, &mut rng);
        cpu.step(&a).unwrap();
    }
    assert!(lit > 0, "{label}: no lander was drawn");
    eprintln!("{label}: 60 steps of {n} frames drawn from the same states agree pixel for pixel");
}

#[test]
fn gpu_matches_cpu_for_every_env() {
    let Some(ctx) = common::gpu_context() else { return };
    for (env, sets, _) in common::variants().filter(|(env, _, _)| gpugym::envs::info(env).unwrap().gpu) {
        let label = format!("{env} {sets:?}");
        let cfg = config(env, sets, ObsMode::State);
        gpugym::with_env!(env, E => {
            one_step_parity::<E>(&ctx, &cfg, &label);
            rollout_parity::<E>(&ctx, &cfg, &label);
            let pixels = config(env, sets, ObsMode::Pixels);
            if env == "lunar_lander" {
                same_state_frame_parity::<E>(&ctx, &pixels, &label);
            } else {
                frame_parity::<E>(&ctx, &pixels, &label);
            }
            if !E::scalar_names(&pixels.params::<E>().unwrap()).is_empty() {
                frame_parity::<E>(&ctx, &config(env, sets, ObsMode::Hybrid), &format!("{label} pixels+state"));
            }
        })
        .unwrap();
    }
}

#[test]
fn gpu_matches_cpu_with_action_repeat() {
    // Three physics steps per step: summed rewards, the first end stops the repeat, and the
    // frame is the one after the last physics step, on both backends.
    let Some(ctx) = common::gpu_context() else { return };
    for env in ["moon", "dino", "cartpole"] {
        let label = format!("{env} action_repeat=3");
        let sets = ["action_repeat=3"];
        gpugym::with_env!(env, E => {
            one_step_parity::<E>(&ctx, &config(env, &sets, ObsMode::State), &label);
            rollout_parity::<E>(&ctx, &config(env, &sets, ObsMode::State), &label);
            frame_parity::<E>(&ctx, &config(env, &sets, ObsMode::Pixels), &label);
        })
        .unwrap();
    }
}

#[test]
fn gpu_reset_matches_cpu_reset_exactly_for_discrete_draws() {
    // Reset draws only uniforms (exact on both sides) and affine maps of them.
    let Some(ctx) = common::gpu_context() else { return };
    let cfg = config("dino", &[], ObsMode::State);
    let (cpu, _) = gpugym::sim::make(&cfg, 1000, 77, gpugym::Backend::Cpu, None).unwrap();
    let (gpu, _) = gpugym::sim::make(&cfg, 1000, 77, gpugym::Backend::Gpu, Some(ctx)).unwrap();
    for (g, c) in gpu.obs().iter().zip(cpu.obs()) {
        assert!(close(*g, *c), "{g} vs {c}");
    }
}

#[test]
fn deferred_outputs_and_device_actions_equal_per_step_readback() {
    // Two batches from the same reset and the same actions: one reads every step back from
    // host actions; the other takes its actions from a device buffer and logs its outputs on
    // the device until one readback at the end. Same device: everything equal, exactly.
    let Some(ctx) = common::gpu_context() else { return };
    let cfg = config("moon", &["moon_radius=120", "min_spawn_dist=100", "max_episode_steps=40"], ObsMode::State);
    let (n, steps) = (24, 90);
    let (mut host, _) = gpugym::sim::make(&cfg, n, 4, gpugym::Backend::Gpu, Some(ctx.clone())).unwrap();
    let (mut dev, _) = gpugym::sim::make(&cfg, n, 4, gpugym::Backend::Gpu, Some(ctx.clone())).unwrap();
    let ad = host.action_space().dim();
    let offset = 16u64; // not at the buffer's start
    let src = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("test actions"),
        size: offset + (n * ad * 4) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut rng = rand::rngs::StdRng::seed_from_u64(8);
    dev.device_mut().expect("a GPU batch has a device side").begin_deferred(steps).unwrap();
    let mut want = Vec::new();
    for _ in 0..steps {
        let a = actions(host.as_ref(), &mut rng);
        host.step(&a).unwrap();
        want.push(host.outputs().clone());
        ctx.queue.write_buffer(&src, offset, bytemuck::cast_slice(&a));
        dev.device_mut().unwrap().step_device_actions(&src, offset).unwrap();
    }
    // One step over what was asked for is refused, naming it.
    let over = dev.device_mut().unwrap().step_device_actions(&src, offset).unwrap_err().to_string();
    assert!(over.contains("deferred steps"), "{over}");
    let got = dev.device_mut().unwrap().end_deferred().unwrap();
    assert_eq!(got.len(), steps);
    let mut ends = 0;
    for (t, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g.rewards, w.rewards, "rewards at step {t}");
        assert_eq!(g.obs, w.obs, "obs at step {t}");
        assert_eq!((&g.terminated, &g.truncated), (&w.terminated, &w.truncated), "flags at step {t}");
        assert_eq!(g.episodes(), w.episodes(), "episodes (return, length, metric) at step {t}");
        for i in (0..n).filter(|&i| w.done(i)) {
            assert_eq!(g.final_obs(i), w.final_obs(i), "final obs of {i} at step {t}");
            ends += 1;
        }
    }
    assert!(ends >= n, "episodes ended inside the log ({ends})");
    assert!(want.iter().any(|w| w.episodes().iter().any(|e| e.metric > 0.0)), "some episode touched the moon");
    // After the log, the getters hold the last step's outputs and per-step readback is back.
    assert_eq!(dev.rewards(), want[steps - 1].rewards.as_slice());
    let a = actions(host.as_ref(), &mut rng);
    host.step(&a).unwrap();
    dev.step(&a).unwrap();
    assert_eq!(dev.rewards(), host.rewards());
    // A misaligned or short source is refused before anything is copied.
    let bad = dev.device_mut().unwrap().step_device_actions(&src, 18).unwrap_err().to_string();
    assert!(bad.contains("device actions") && bad.contains("offset 18"), "{bad}");
    let mut cpu = gpugym::sim::make(&cfg, n, 4, gpugym::Backend::Cpu, None).unwrap().0;
    assert!(cpu.device_mut().is_none(), "the CPU batch takes no device actions and defers nothing");
}
