//! EnvPool's test trio for every env and variant: same seed same trajectory, other seed
//! other trajectory, observations finite and inside their declared bounds (state mode, 100k
//! random steps) and pixels only in the env's gray levels (pixel mode).

mod common;

use gpugym::sim::{VecEnv, make_cpu};
use gpugym::{EnvConfig, ObsMode};
use rand::SeedableRng;

fn config(env: &str, sets: &[&str], obs: ObsMode) -> EnvConfig {
    let mut c = EnvConfig::new(env).unwrap();
    for s in sets {
        c.set(s).unwrap();
    }
    c.obs = Some(obs);
    c
}

/// A trajectory digest: every output of every step, as bits.
fn rollout(cfg: &EnvConfig, n: usize, steps: usize, seed: u32, mut check: impl FnMut(&dyn VecEnv)) -> Vec<u32> {
    let mut env = make_cpu(cfg, n, seed).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed as u64 + 1000);
    let mut a = vec![0.0; n * env.action_space().dim()];
    let mut digest = Vec::new();
    let mut px = vec![0u8; if env.obs_mode() == ObsMode::Pixels { n * 4 * 4096 } else { 0 }];
    for _ in 0..steps {
        env.action_space().sample(&mut rng, &mut a);
        env.step(&a).unwrap();
        check(env.as_ref());
        digest.extend(env.obs().iter().map(|x| x.to_bits()));
        digest.extend(env.rewards().iter().map(|x| x.to_bits()));
        digest.extend(env.terminated().iter().chain(env.truncated()).map(|&x| x as u32));
        if !px.is_empty() {
            env.pixels_into(&mut px).unwrap();
            digest.extend(px.chunks(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])));
        }
    }
    digest
}

#[test]
fn same_seed_same_trajectory_other_seed_other_trajectory() {
    for (env, sets, _) in common::variants() {
        for obs in [ObsMode::State, ObsMode::Pixels] {
            let cfg = config(env, sets, obs);
            let a = rollout(&cfg, 16, 300, 7, |_| {});
            let b = rollout(&cfg, 16, 300, 7, |_| {});
            let c = rollout(&cfg, 16, 300, 8, |_| {});
            assert!(a == b, "{env} {sets:?} {obs:?}: same seed gave different trajectories");
            assert!(a != c, "{env} {sets:?} {obs:?}: other seed gave the same trajectory");
        }
    }
}

#[test]
fn observations_are_finite_and_in_bounds_over_100k_random_steps() {
    for (env, sets, _) in common::variants() {
        let cfg = config(env, sets, ObsMode::State);
        let mut worst = 0.0f32;
        let (lo, hi) = make_cpu(&cfg, 1, 0).unwrap().obs_bounds();
        let mut check_vec = |o: &[f32], what: &str| {
            for (j, &v) in o.iter().enumerate() {
                assert!(v.is_finite(), "{env} {sets:?}: {what} component {j} is {v}");
                assert!(
                    v >= lo[j] && v <= hi[j],
                    "{env} {sets:?}: {what} component {j} = {v} outside [{}, {}]",
                    lo[j],
                    hi[j]
                );
                worst = worst.max(v.abs());
            }
        };
        rollout(&cfg, 100, 1000, 3, |e| {
            let d = e.obs_dim();
            for i in 0..e.num_envs() {
                check_vec(&e.obs()[i * d..(i + 1) * d], "obs");
                assert!(e.rewards()[i].is_finite(), "{env}: reward {}", e.rewards()[i]);
                if e.terminated()[i] != 0 || e.truncated()[i] != 0 {
                    check_vec(e.final_obs(i), "final obs");
                }
            }
        });
        assert!(worst > 0.0, "{env}: observations never moved");
    }
}

#[test]
fn pixels_hold_only_the_env_gray_levels_and_show_something() {
    for (env, sets, levels) in common::variants() {
        let cfg = config(env, sets, ObsMode::Pixels);
        let mut seen = [false; 256];
        rollout(&cfg, 32, 100, 5, |e| {
            let mut px = vec![0u8; e.num_envs() * 4 * 4096];
            e.pixels_into(&mut px).unwrap();
            for &p in &px {
                seen[p as usize] = true;
            }
        });
        for (v, &s) in seen.iter().enumerate() {
            if s {
                assert!(levels.contains(&(v as u8)), "{env} {sets:?}: gray level {v} is not one of {levels:?}");
            }
        }
        // Every level but the background appears at least once.
        for &l in levels {
            assert!(seen[l as usize], "{env} {sets:?}: level {l} never drawn");
        }
    }
}

#[test]
fn thread_count_does_not_change_results() {
    for env in ["moon", "dino", "cartpole"] {
        let cfg = config(env, &[], ObsMode::State);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| rollout(&cfg, 20_000, 20, 1, |_| {}));
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap()
            .install(|| rollout(&cfg, 20_000, 20, 1, |_| {}));
        assert!(one == two, "{env}: 1 and 2 threads disagree");
    }
}

/// The CPU's SIMD path (`sim::lanes`, full blocks of 16 instances in state mode) gives the
/// scalar loop's results bit for bit: a plain `step` takes it, a `step_holding` that holds
/// nothing takes the one-at-a-time loop, and 53 instances are three blocks and a tail.
/// Compared: observations, rewards, flags, and each finished episode's record and final
/// observation.
#[test]
fn the_lane_step_equals_the_one_at_a_time_step() {
    for (env, sets, _) in common::variants() {
        let cfg = config(env, sets, ObsMode::State);
        let n = 53;
        let mut lanes = make_cpu(&cfg, n, 3).unwrap();
        let mut scalar = make_cpu(&cfg, n, 3).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let mut a = vec![0.0; n * lanes.action_space().dim()];
        let (hold, mut ends) = (vec![0u8; n], 0);
        for t in 0..2100 {
            lanes.action_space().sample(&mut rng, &mut a);
            lanes.step(&a).unwrap();
            scalar.step_holding(&a, &hold).unwrap();
            let bits = |e: &dyn VecEnv| {
                let mut v: Vec<u32> = e.obs().iter().chain(e.rewards()).map(|x| x.to_bits()).collect();
                v.extend(e.terminated().iter().chain(e.truncated()).map(|&x| x as u32));
                // The finished instances' final observations and episode records (the lane
                // path restarts them block by block, the one-at-a-time loop in a second pass).
                for st in e.episodes() {
                    v.extend([st.env_index as u32, st.ret.to_bits(), st.length, st.metric.to_bits()]);
                    v.extend(e.final_obs(st.env_index).iter().map(|x| x.to_bits()));
                }
                v
            };
            assert!(bits(lanes.as_ref()) == bits(scalar.as_ref()), "{env} {sets:?}: step {t} differs");
            ends += lanes.terminated().iter().chain(lanes.truncated()).filter(|&&x| x != 0).count();
        }
        assert!(ends > 0, "{env} {sets:?}: no episode ended, the resets were not compared");
    }
}
