//! The batch layer's contract, written once for all envs: same-step auto-reset with the
//! final observation kept, Gymnasium's truncation, episode statistics, the frame stack.

use gpugym::ObsMode;
use gpugym::envs::Env;
use gpugym::envs::cartpole::{CartPole, CartPoleParams};
use gpugym::envs::moon::{Moon, MoonParams};
use gpugym::render::{FRAME_PIXELS, StackView};
use gpugym::rng::{Rng, episode_key};
use gpugym::sim::{BatchConfig, CpuVecEnv, VecEnv};
use rand::{RngExt, SeedableRng};

fn batch(n: usize, seed: u32, obs: ObsMode) -> BatchConfig {
    BatchConfig { num_envs: n, seed, obs, action_repeat: 1 }
}

fn observe<E: Env>(s: &E::State, p: &E::Params) -> Vec<f32> {
    let mut o = vec![0.0; E::obs_dim(p)];
    E::observe(s, p, &mut o);
    o
}

#[test]
fn reset_obs_comes_from_the_episode_key() {
    let p = CartPoleParams::default();
    let env = CpuVecEnv::<CartPole>::new("cartpole", p.clone(), batch(5, 11, ObsMode::State)).unwrap();
    for i in 0..5 {
        let s = CartPole::reset(&mut Rng::new(episode_key(11, i as u32, 0), 0), &p);
        assert_eq!(&env.obs()[i * 4..i * 4 + 4], observe::<CartPole>(&s, &p).as_slice());
        assert!(env.obs()[i * 4..i * 4 + 4].iter().all(|v| v.abs() <= 0.05));
    }
}

#[test]
fn done_instances_reset_in_the_same_step_and_keep_their_final_obs() {
    let p = CartPoleParams::default();
    let n = 64;
    let mut env = CpuVecEnv::<CartPole>::new("cartpole", p.clone(), batch(n, 3, ObsMode::State)).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let mut returns = vec![0.0f32; n];
    let mut lengths = vec![0u32; n];
    let mut finished = 0;
    for _ in 0..400 {
        let prev: Vec<_> = env.states().to_vec();
        let a: Vec<u32> = (0..n).map(|_| rng.random_range(0..2)).collect();
        env.step_discrete(&a).unwrap();
        let stats = env.episodes();
        for i in 0..n {
            returns[i] += env.rewards()[i];
            lengths[i] += 1;
            // The final state is the reference step of the previous state.
            let mut s = prev[i];
            let out = CartPole::step(&mut s, &[a[i] as f32], &mut Rng::new(0, 0), &p);
            let done = env.terminated()[i] != 0 || env.truncated()[i] != 0;
            assert_eq!(out.terminated, env.terminated()[i] != 0);
            if done {
                finished += 1;
                assert_eq!(env.final_obs(i), observe::<CartPole>(&s, &p).as_slice(), "final obs of {i}");
                let m = env.meta()[i];
                assert_eq!(m.t, 0);
                let fresh = CartPole::reset(&mut Rng::new(episode_key(3, i as u32, m.episode), 0), &p);
                assert_eq!(
                    &env.obs()[i * 4..i * 4 + 4],
                    observe::<CartPole>(&fresh, &p).as_slice(),
                    "reset obs of {i}"
                );
                let st = stats.iter().find(|e| e.env_index == i).expect("an episode stat for every done instance");
                assert_eq!(st.length, lengths[i]);
                assert!((st.ret - returns[i]).abs() < 1e-3);
                returns[i] = 0.0;
                lengths[i] = 0;
            } else {
                assert_eq!(&env.obs()[i * 4..i * 4 + 4], observe::<CartPole>(&s, &p).as_slice());
            }
        }
        assert_eq!(stats.len(), (0..n).filter(|&i| env.terminated()[i] != 0 || env.truncated()[i] != 0).count());
    }
    assert!(finished > 100, "only {finished} episodes finished");
}

#[test]
fn truncation_follows_max_episode_steps() {
    let p = CartPoleParams { max_episode_steps: 5, ..Default::default() };
    let mut env = CpuVecEnv::<CartPole>::new("cartpole", p, batch(8, 0, ObsMode::State)).unwrap();
    // Alternate pushes so no pole falls within 5 steps.
    for t in 1..=15u32 {
        let a: Vec<u32> = vec![t % 2; 8];
        env.step_discrete(&a).unwrap();
        let expect = (t % 5 == 0) as u8;
        assert!(env.truncated().iter().all(|&x| x == expect), "step {t}: {:?}", env.truncated());
        assert!(env.terminated().iter().all(|&x| x == 0));
        if expect == 1 {
            let stats = env.episodes();
            assert_eq!(stats.len(), 8);
            assert!(stats.iter().all(|s| s.length == 5 && s.ret == 5.0 && s.truncated && !s.terminated));
            assert!(env.meta().iter().all(|m| m.episode == t / 5));
        }
    }
}

fn frames(env: &CpuVecEnv<Moon>, i: usize) -> Vec<Vec<u8>> {
    let mut px = vec![0u8; env.num_envs() * 4 * FRAME_PIXELS];
    env.pixels_into(&mut px).unwrap();
    let s = &px[i * 4 * FRAME_PIXELS..(i + 1) * 4 * FRAME_PIXELS];
    s.chunks(FRAME_PIXELS).map(|c| c.to_vec()).collect()
}

fn draw(s: &<Moon as Env>::State, p: &MoonParams) -> Vec<u8> {
    let mut f = vec![0u8; FRAME_PIXELS];
    gpugym::render::rasterize(&Moon::draw(s, p), &mut f);
    f
}

#[test]
fn frame_stack_pads_with_the_first_frame_and_keeps_the_final_stack() {
    // A 6-step episode limit makes every instance finish at steps 6, 12, ...
    let p = MoonParams { max_episode_steps: 6, ..Default::default() };
    let mut env = CpuVecEnv::<Moon>::new("moon", p.clone(), batch(3, 9, ObsMode::Pixels)).unwrap();
    let first = draw(&env.states()[1], &p);
    assert!(frames(&env, 1).iter().all(|f| *f == first), "after reset all four frames are the first");
    let thrust = [0.0, 0.6, 1.0].repeat(3);
    let mut history = vec![first.clone()];
    for t in 1..=6 {
        env.step(&thrust).unwrap();
        if t < 6 {
            history.push(draw(&env.states()[1], &p));
            let f = frames(&env, 1);
            let h = history.len();
            let want: Vec<&Vec<u8>> = (0..4).map(|j| &history[(h as i64 - 4 + j as i64).max(0) as usize]).collect();
            assert!(
                f.iter().zip(&want).all(|(a, b)| a == *b),
                "step {t}: stack is not the last four frames, oldest first, padded"
            );
        }
    }
    // Step 6 truncated every instance: the final stack ends with the terminal frame.
    assert!(env.truncated().iter().all(|&x| x == 1));
    let mut fin = vec![0u8; 4 * FRAME_PIXELS];
    env.final_pixels_into(1, &mut fin).unwrap();
    let terminal = draw(&env.final_states()[1], &p);
    assert_eq!(&fin[3 * FRAME_PIXELS..], terminal.as_slice());
    assert_eq!(&fin[2 * FRAME_PIXELS..3 * FRAME_PIXELS], history[5].as_slice());
    assert_eq!(&fin[..FRAME_PIXELS], history[3].as_slice());
    // ... and the new episode's stack is its first frame four times.
    let fresh = draw(&env.states()[1], &p);
    assert_ne!(fresh, terminal);
    assert!(frames(&env, 1).iter().all(|f| *f == fresh));
    assert_eq!(StackView(env.meta()[1].stack).len(), 1);
}

#[test]
fn action_repeat_is_k_plain_steps_with_summed_rewards_stopping_at_the_end() {
    let p = MoonParams::default();
    let mut rep =
        CpuVecEnv::<Moon>::new("moon", p.clone(), BatchConfig { action_repeat: 3, ..batch(1, 7, ObsMode::State) })
            .unwrap();
    let mut plain = CpuVecEnv::<Moon>::new("moon", p.clone(), batch(1, 7, ObsMode::State)).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let (mut ends, mut short) = (0, 0);
    for t in 0..3000 {
        let a: Vec<f32> = (0..3).map(|_| rng.random_range(-1.0..=1.0)).collect();
        rep.step(&a).unwrap();
        let (mut r, mut k) = (0.0, 0);
        while k < 3 {
            plain.step(&a).unwrap();
            r += plain.rewards()[0];
            k += 1;
            if plain.terminated()[0] | plain.truncated()[0] != 0 {
                break;
            }
        }
        assert_eq!(rep.rewards()[0], r, "step {t}: summed reward");
        assert_eq!(
            (rep.terminated()[0], rep.truncated()[0]),
            (plain.terminated()[0], plain.truncated()[0]),
            "step {t}"
        );
        assert_eq!(rep.obs(), plain.obs(), "step {t}: observation after the last physics step");
        assert_eq!(rep.episodes(), plain.episodes(), "step {t}: episode stats count physics steps");
        ends += rep.episodes().len();
        short += (k < 3) as usize;
    }
    assert!(ends >= 2 && short >= 1, "episodes ended ({ends}), one inside a repeat ({short})");
    let bad = CpuVecEnv::<Moon>::new("moon", p, BatchConfig { action_repeat: 0, ..batch(1, 7, ObsMode::State) });
    assert!(bad.err().expect("action_repeat 0 is refused").to_string().contains("action_repeat"));
}

#[test]
fn held_instances_stay_as_they_are_and_the_others_step_as_in_a_plain_step() {
    // Moon in both obs modes: held instances keep state, observation, frame stack and RNG
    // position (reward 0, not done); the others match a batch that stepped normally.
    for obs in [ObsMode::State, ObsMode::Pixels] {
        let p = MoonParams::default();
        let n = 6;
        let mut held = CpuVecEnv::<Moon>::new("moon", p.clone(), batch(n, 4, obs)).unwrap();
        let mut plain = CpuVecEnv::<Moon>::new("moon", p.clone(), batch(n, 4, obs)).unwrap();
        let hold = [1u8, 0, 0, 1, 0, 0];
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        for _ in 0..5 {
            let a: Vec<f32> = (0..n * 3).map(|_| rng.random_range(-1.0..1.0)).collect();
            let (states, meta) = (held.states().to_vec(), held.meta().to_vec());
            let (obs_before, ring_before) = (held.obs().to_vec(), held.frame_ring().to_vec());
            // Held instances' actions are ignored, even invalid ones.
            let mut with_bad = a.clone();
            with_bad[0] = f32::NAN;
            with_bad[10] = 7.0;
            held.step_holding(&with_bad, &hold).unwrap();
            plain.step(&a).unwrap();
            for i in 0..n {
                if hold[i] != 0 {
                    assert_eq!(held.states()[i], states[i]);
                    assert_eq!(held.meta()[i], meta[i]);
                    assert_eq!((held.rewards()[i], held.terminated()[i], held.truncated()[i]), (0.0, 0, 0));
                    if obs == ObsMode::State {
                        assert_eq!(held.obs()[i * 8..i * 8 + 8], obs_before[i * 8..i * 8 + 8]);
                    } else {
                        let rb = held.frame_ring().len() / n;
                        assert_eq!(held.frame_ring()[i * rb..(i + 1) * rb], ring_before[i * rb..(i + 1) * rb]);
                    }
                } else {
                    assert_eq!(held.states()[i], plain.states()[i], "instance {i}");
                    assert_eq!(held.rewards()[i], plain.rewards()[i]);
                }
            }
            // Keep the held ones in step with the plain batch for the next round.
            let mut s = plain.states().to_vec();
            let mut m = plain.meta().to_vec();
            for i in (0..n).filter(|&i| hold[i] != 0) {
                s[i] = held.states()[i];
                m[i] = held.meta()[i];
            }
            plain.states_mut().copy_from_slice(&s);
            plain.meta_mut().copy_from_slice(&m);
        }
        // A held instance's action is not checked, the others' are.
        let mut a = vec![0.0f32; n * 3];
        a[3 * 2] = 5.0;
        let err = held.step_holding(&a, &hold).unwrap_err().to_string();
        assert!(err.contains("instance 2"), "{err}");
        assert!(held.step_holding(&a, &[0u8; 2]).unwrap_err().to_string().contains("hold"));
    }
}

/// A batch whose frame rings pass the size at which frames are written with non-temporal
/// stores (64 MiB: 3,300 instances of 20 KiB) holds the same frames: the newest frame of
/// every stack is the state drawn by the reference rasteriser, after each of a few steps
/// with episodes ending (the final stacks included).
#[test]
fn large_batches_write_the_same_frames() {
    let p = MoonParams { max_episode_steps: 3, ..Default::default() };
    let n = 3300;
    let mut env = CpuVecEnv::<Moon>::new("moon", p.clone(), batch(n, 2, ObsMode::Pixels)).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let mut px = vec![0u8; n * 4 * FRAME_PIXELS];
    let mut fin = vec![0u8; 4 * FRAME_PIXELS];
    for t in 0..4 {
        let a: Vec<f32> = (0..n * 3).map(|_| rng.random_range(0.0..1.0)).collect();
        env.step(&a).unwrap();
        env.pixels_into(&mut px).unwrap();
        for i in (0..n).step_by(97) {
            let newest = &px[(i * 4 + 3) * FRAME_PIXELS..(i * 4 + 4) * FRAME_PIXELS];
            assert_eq!(newest, draw(&env.states()[i], &p).as_slice(), "step {t}, instance {i}");
            if env.truncated()[i] == 1 {
                env.final_pixels_into(i, &mut fin).unwrap();
                assert_eq!(&fin[3 * FRAME_PIXELS..], draw(&env.final_states()[i], &p).as_slice());
            }
        }
    }
}

/// A pixel batch's state observations are those a state batch of the same seed observes
/// after the same actions; a buffer of the wrong size is refused, naming the shape.
#[test]
fn a_pixel_batch_reports_the_state_observations_of_its_instances() {
    let p = MoonParams::default();
    let n = 24;
    let mut px = CpuVecEnv::<Moon>::new("moon", p.clone(), batch(n, 5, ObsMode::Pixels)).unwrap();
    let mut st = CpuVecEnv::<Moon>::new("moon", p.clone(), batch(n, 5, ObsMode::State)).unwrap();
    let od = Moon::obs_dim(&p);
    let mut got = vec![0.0f32; n * od];
    let mut rng = rand::rngs::StdRng::seed_from_u64(8);
    let mut moved = false;
    for t in 0..30 {
        px.state_obs_into(&mut got).unwrap();
        assert_eq!(got, st.obs(), "step {t}");
        let a: Vec<f32> = (0..n * 3).map(|_| rng.random_range(-1.0..1.0)).collect();
        px.step(&a).unwrap();
        st.step(&a).unwrap();
        moved |= got != st.obs();
    }
    assert!(moved, "the observations changed over the steps");
    let e = px.state_obs_into(&mut vec![0.0; n * od - 1]).expect_err("short buffer").to_string();
    assert!(e.contains("state observation") && e.contains(&format!("[{n}, {od}]")), "{e}");
}

/// `pixels+state`: the same frames as a pixel batch of the same seed, and beside them the
/// env's scalars of the current states; an instance that finished keeps its final state's
/// scalars (and its final stack) while its new episode's scalars are the reset state's.
#[test]
fn a_hybrid_batch_gives_the_frames_and_the_scalars_of_its_states() {
    use gpugym::envs::assault::{Assault, AssaultParams};
    let p = AssaultParams { heat_per_shot: 0.3, ..AssaultParams::default() };
    let n = 16;
    let mut hy = CpuVecEnv::<Assault>::new("assault", p.clone(), batch(n, 4, ObsMode::Hybrid)).unwrap();
    let mut px = CpuVecEnv::<Assault>::new("assault", p.clone(), batch(n, 4, ObsMode::Pixels)).unwrap();
    assert_eq!(hy.spec().scalar_names, ["lives", "heat"]);
    assert_eq!((hy.scalar_dim(), px.scalar_dim(), px.obs().len()), (2, 0, 0));
    let scalars = |s: &<Assault as Env>::State| {
        let mut o = [0.0f32; 2];
        Assault::scalars(s, &p, &mut o);
        o
    };
    let (mut a, mut b) = (vec![0u8; n * 4 * FRAME_PIXELS], vec![0u8; n * 4 * FRAME_PIXELS]);
    let mut rng = rand::rngs::StdRng::seed_from_u64(2);
    let (mut ends, mut hot) = (0, false);
    for t in 0..3000 {
        hy.pixels_into(&mut a).unwrap();
        px.pixels_into(&mut b).unwrap();
        assert!(a == b, "step {t}: the frames of the two batches");
        for i in 0..n {
            assert_eq!(&hy.obs()[2 * i..2 * i + 2], scalars(&hy.states()[i]), "step {t}, instance {i}");
            if hy.terminated()[i] | hy.truncated()[i] != 0 {
                assert_eq!(hy.final_obs(i), scalars(&hy.final_states()[i]), "step {t}, instance {i}'s final scalars");
                assert_eq!(hy.final_obs(i)[0], 0.0, "a finished game has no lives left");
                assert_eq!(hy.obs()[2 * i], 1.0, "the next game starts with four lives");
                ends += 1;
            }
            hot |= hy.obs()[2 * i + 1] > 0.5;
        }
        let act: Vec<f32> = (0..n).map(|_| rng.random_range(0..4) as f32).collect();
        hy.step(&act).unwrap();
        px.step(&act).unwrap();
    }
    assert!(ends >= 4 && hot, "episodes ended ({ends}) and the heat rose above 0.5 ({hot})");
}

/// An env without scalars refuses `pixels+state`, naming itself and the envs that have them.
#[test]
fn a_hybrid_batch_of_an_env_without_scalars_is_refused() {
    let e =
        CpuVecEnv::<Moon>::new("moon", MoonParams::default(), batch(2, 0, ObsMode::Hybrid)).err().unwrap().to_string();
    assert!(e.contains("pixels+state") && e.contains("moon exposes no scalars") && e.contains("assault"), "{e}");
}
