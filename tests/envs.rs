//! Behaviour each env's spec promises, one situation at a time.

use bytemuck::Zeroable;
use gpugym::envs::dino::{Dino, DinoParams};
use gpugym::envs::lander::{Lander, LanderParams};
use gpugym::envs::moon::{Moon, MoonParams};
use gpugym::envs::quadcopter::{QuadMode, Quadcopter, QuadcopterParams, QuadcopterState};
use gpugym::envs::{ActionMode, Env};
use gpugym::rng::{Rng, episode_key};

fn rng() -> Rng {
    Rng::new(episode_key(1, 0, 0), 1)
}

#[test]
fn moon_touch_scores_and_respawns_the_moon() {
    let p = MoonParams::default();
    let mut s = Moon::reset(&mut rng(), &p);
    (s.x, s.y, s.moon_x, s.moon_y, s.steps_since_spawn) = (400.0, 300.0, 420.0, 300.0, 10);
    let out = Moon::step(&mut s, &[0.0, 0.0, 0.0], &mut rng(), &p);
    assert_eq!(s.hits, 1);
    assert_eq!(s.steps_since_spawn, 0);
    assert!((s.moon_x - s.x).hypot(s.moon_y - s.y) >= p.min_spawn_dist);
    // 1000 + (2000 - 2 * 11) from the touch, shaping terms are a few units at most.
    assert!((out.reward / p.reward_scale - 2978.0).abs() < 30.0, "{}", out.reward);
    assert!(!out.terminated);
}

#[test]
fn moon_bounces_off_walls_and_controls_map_as_specified() {
    let p = MoonParams { gravity: 0.0, ..Default::default() };
    let mut s = Moon::reset(&mut rng(), &p);
    (s.x, s.y, s.vx, s.vy, s.moon_x, s.moon_y) = (11.0, 300.0, -3.0, 0.0, 700.0, 500.0);
    Moon::step(&mut s, &[0.0, 0.0, -1.0], &mut rng(), &p);
    assert_eq!(s.x, p.rocket_radius);
    assert_eq!(s.vx, 3.0);
    // a0 strong right rotation, a1 weak left: net -3 + 1.5 degrees.
    let a0 = s.angle;
    Moon::step(&mut s, &[0.9, 0.3, -1.0], &mut rng(), &p);
    assert!((s.angle - (a0 - 1.5)).abs() < 1e-4);
    // Discrete 12 actions: 11 = rotate right (2) * 4 + strong thrust (3).
    let pd = MoonParams { action_mode: ActionMode::Discrete, gravity: 0.0, ..Default::default() };
    let mut s = Moon::reset(&mut rng(), &pd);
    (s.vx, s.vy, s.angle) = (0.0, 0.0, 0.0);
    Moon::step(&mut s, &[11.0], &mut rng(), &pd);
    assert_eq!(s.angle, -3.0);
    assert!((s.vx.hypot(s.vy) - pd.thrust).abs() < 1e-5);
}

#[test]
fn moon_terminates_after_300_stationary_steps() {
    let p = MoonParams { gravity: 0.0, ..Default::default() };
    let mut s = Moon::reset(&mut rng(), &p);
    for t in 1..=301 {
        let out = Moon::step(&mut s, &[0.0, 0.0, -1.0], &mut rng(), &p);
        assert_eq!(out.terminated, t == 301, "step {t}");
        if out.terminated {
            assert!(out.reward / p.reward_scale < -90.0);
        }
    }
}

fn lander_over_platform(p: &LanderParams, vy: f32, angle: f32) -> gpugym::envs::lander::LanderState {
    let mut s = Lander::reset(&mut rng(), p);
    s.x = s.platform_x + 50.0;
    s.y = p.platform_y - p.rocket_radius - 0.5;
    (s.vx, s.vy, s.angle) = (0.3, vy, angle);
    s
}

#[test]
fn lander_lands_gently_crashes_hard_and_source_preset_accepts_any_touch() {
    let p = LanderParams::default();
    let mut s = lander_over_platform(&p, 0.5, 5.0);
    let out = Lander::step(&mut s, &[0.0], &mut rng(), &p);
    assert!(!out.terminated && out.reward > 900.0, "{out:?}");
    assert_eq!((s.landings, s.y, s.vy), (1, 100.0, 0.0), "respawned at the random_x spawn height");

    let mut s = lander_over_platform(&p, 4.0, 0.0);
    let out = Lander::step(&mut s, &[0.0], &mut rng(), &p);
    assert!(out.terminated && out.reward < -90.0, "too fast: {out:?}");
    let mut s = lander_over_platform(&p, 0.5, 40.0);
    assert!(Lander::step(&mut s, &[0.0], &mut rng(), &p).terminated, "too tilted");

    let src = Lander::preset("source").unwrap();
    let mut s = lander_over_platform(&src, 4.0, 40.0);
    let out = Lander::step(&mut s, &[0.0], &mut rng(), &src);
    assert!(!out.terminated && s.landings == 1);
}

#[test]
fn lander_crashes_off_screen() {
    let p = LanderParams::default();
    let mut s = Lander::reset(&mut rng(), &p);
    (s.x, s.vx) = (2.0, -5.0);
    assert!(Lander::step(&mut s, &[0.0], &mut rng(), &p).terminated);
}

#[test]
fn quadcopter_one_d_follows_the_thesis_equations() {
    let p = QuadcopterParams::default();
    let mut s = QuadcopterState { y: 300.0, ..QuadcopterState::zeroed() };
    let out = Quadcopter::step(&mut s, &[1.0], &mut rng(), &p);
    assert!((s.vy - 2.02).abs() < 1e-5 && (s.y - 300.202).abs() < 1e-4, "{s:?}");
    assert!((out.reward + 0.00202).abs() < 1e-5);
    let mut s = QuadcopterState { y: 101.0, vy: -20.0, ..QuadcopterState::zeroed() };
    assert!(Quadcopter::step(&mut s, &[0.0], &mut rng(), &p).terminated);
    // Source preset: the thesis's fixed start at 300.
    let src = Quadcopter::preset("source").unwrap();
    assert_eq!(Quadcopter::reset(&mut rng(), &src).y, 300.0);
}

#[test]
fn planar_quadcopter_hovers_with_equal_rotors_and_spins_with_unequal() {
    let p = QuadcopterParams { mode: QuadMode::Planar, ..Default::default() };
    let mut s = QuadcopterState { x: 300.0, y: 300.0, ..QuadcopterState::zeroed() };
    let hover = p.gravity / 2.0;
    for _ in 0..100 {
        assert!(!Quadcopter::step(&mut s, &[hover, hover], &mut rng(), &p).terminated);
    }
    assert!((s.y - 300.0).abs() < 1e-3 && s.theta == 0.0, "{s:?}");
    Quadcopter::step(&mut s, &[hover - 1.0, hover + 1.0], &mut rng(), &p);
    assert!(s.omega > 0.0, "a stronger right rotor turns counter-clockwise");
}

/// Dino policies: (name, policy(obs) -> action).
fn dino_survives(policy: impl Fn(&[f32]) -> u32, steps: u32) -> bool {
    let p = DinoParams::default();
    let mut r = Rng::new(episode_key(5, 0, 0), 0);
    let mut s = Dino::reset(&mut r, &p);
    let mut o = [0.0; 4];
    for t in 1..=steps {
        Dino::observe(&s, &p, &mut o);
        let a = policy(&o);
        if Dino::step(&mut s, &[a as f32], &mut Rng::new(episode_key(5, 0, 0), t), &p).terminated {
            return false;
        }
    }
    true
}

#[test]
fn dino_needs_both_jump_and_duck() {
    // obs: [height, ducking, distance to next / W, 1 low | 0 high]
    let smart = |o: &[f32]| {
        if o[3] == 1.0 && o[2] < 0.1 && o[2] > -0.05 {
            1
        } else if o[3] == 0.0 && o[2] < 0.12 {
            2
        } else {
            0
        }
    };
    assert!(dino_survives(smart, 5000), "jump low, duck high survives");
    assert!(!dino_survives(|_| 0, 5000), "standing still dies");
    assert!(!dino_survives(|_| 1, 5000), "jumping everything dies (high obstacles are too tall)");
    assert!(!dino_survives(|_| 2, 5000), "ducking everything dies (low obstacles are too tall)");
}

/// The README's table of what works has one row per registered env.
#[test]
fn the_readme_table_lists_every_registered_env() {
    let readme = include_str!("../README.md");
    let mut rows: Vec<&str> =
        readme.lines().filter_map(|l| l.strip_prefix("| `")).filter_map(|l| l.split('`').next()).collect();
    let mut names: Vec<&str> = gpugym::envs::REGISTRY.iter().map(|i| i.name).collect();
    rows.sort();
    names.sort();
    assert_eq!(rows, names, "README.md's env table against the registry");
}

/// The GPU's scene holds `SCENE_SHAPES` shapes and drops the rest, so every env's draw must
/// fit it: checked on the CPU's scenes over random rollouts (no adapter needed); and its
/// observation array `OBS_MAX` floats.
#[test]
fn every_draw_fits_the_gpu_scene() {
    use gpugym::EnvConfig;
    use rand::SeedableRng;
    for info in gpugym::envs::REGISTRY {
        for sets in info.test_variants {
            let mut cfg = EnvConfig::new(info.name).unwrap();
            for s in *sets {
                cfg.set(s).unwrap();
            }
            gpugym::with_env!(info.name, E => {
                let p = cfg.params::<E>().unwrap();
                let mut most = 0;
                let mut draws = rand::rngs::StdRng::seed_from_u64(4);
                for i in 0..8u32 {
                    let mut s = E::reset(&mut Rng::new(episode_key(3, i, 0), 0), &p);
                    for t in 0..100u32 {
                        most = most.max(E::draw(&s, &p).shapes().len());
                        let mut a = vec![0.0; E::action_space(&p).dim()];
                        E::action_space(&p).sample(&mut draws, &mut a);
                        if E::step(&mut s, &a, &mut Rng::new(episode_key(3, i, 0), t + 1), &p).terminated {
                            break;
                        }
                    }
                }
                assert!(most <= E::SCENE_SHAPES, "{} {sets:?}: a scene of {most} shapes, the GPU's holds {}", info.name, E::SCENE_SHAPES);
                assert!(E::obs_dim(&p) <= E::OBS_MAX, "{} {sets:?}: {} observation floats, the GPU's hold {}", info.name, E::obs_dim(&p), E::OBS_MAX);
            })
            .unwrap();
        }
    }
}

/// The scalars `pixels+state` gives (where an env has them) are finite and within the bounds
/// the env declares, one bound pair per name, over random rollouts of every test variant.
#[test]
fn every_envs_scalars_lie_in_their_bounds() {
    use gpugym::EnvConfig;
    use rand::SeedableRng;
    let mut checked = 0;
    for info in gpugym::envs::REGISTRY {
        for sets in info.test_variants {
            let mut cfg = EnvConfig::new(info.name).unwrap();
            for s in *sets {
                cfg.set(s).unwrap();
            }
            gpugym::with_env!(info.name, E => {
                let p = cfg.params::<E>().unwrap();
                let k = E::scalar_names(&p).len();
                let (lo, hi) = E::scalar_bounds(&p);
                assert_eq!((lo.len(), hi.len()), (k, k), "{} {sets:?}: bounds per scalar", info.name);
                let mut draws = rand::rngs::StdRng::seed_from_u64(5);
                let mut out = vec![0.0f32; k];
                for i in 0..8u32 {
                    let mut s = E::reset(&mut Rng::new(episode_key(6, i, 0), 0), &p);
                    for t in 0..400u32 {
                        E::scalars(&s, &p, &mut out);
                        for (j, v) in out.iter().enumerate() {
                            assert!(v.is_finite() && *v >= lo[j] && *v <= hi[j], "{} {sets:?}: {} = {v}, bounds {} to {}", info.name, E::scalar_names(&p)[j], lo[j], hi[j]);
                        }
                        checked += k;
                        let mut a = vec![0.0; E::action_space(&p).dim()];
                        E::action_space(&p).sample(&mut draws, &mut a);
                        if E::step(&mut s, &a, &mut Rng::new(episode_key(6, i, 0), t + 1), &p).terminated {
                            break;
                        }
                    }
                }
            })
            .unwrap();
        }
    }
    assert!(checked > 1000, "some env has scalars ({checked} checked)");
}
