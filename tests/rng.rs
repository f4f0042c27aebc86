//! Known-answer vectors for the counter-based RNG. The expected values were computed by an
//! independent Python implementation of the spec in `src/rng.rs`
//! (`tests/fixtures/rng_vectors.py`), so a change to the hash or the key schedule, on the CPU
//! or in WGSL (which the GPU parity tests compare against this), fails here.

use gpugym::rng::{Rng, episode_key, pcg};

#[test]
fn pcg_known_answers() {
    for (v, want) in [
        (0u32, 129_708_002u32),
        (1, 2_831_084_092),
        (2, 2_055_130_248),
        (0xdead_beef, 1_730_779_506),
        (u32::MAX, 3_861_530_882),
    ] {
        assert_eq!(pcg(v), want, "pcg({v})");
    }
}

#[test]
fn episode_keys_and_draws_known_answers() {
    #[allow(clippy::type_complexity)]
    let cases: [((u32, u32, u32), u32, [u32; 3], [u32; 2]); 4] = [
        ((0, 0, 0), 2_145_236_065, [920_646_579, 1_257_199, 1_500_699_629], [1_403_622_375, 1_013_008_327]),
        ((1, 2, 3), 604_675_008, [2_525_554_225, 1_388_765_132, 1_074_252_213], [90_284_551, 110_241_618]),
        ((42, 4095, 7), 3_558_456_943, [1_824_834_367, 351_145_107, 1_567_192_894], [21_902_626, 1_004_071_447]),
        (
            (u32::MAX, 65535, 1000),
            2_657_962_689,
            [774_487_616, 419_631_638, 3_958_415_594],
            [2_484_541_822, 286_882_740],
        ),
    ];
    for ((seed, env, ep), key, stream0, stream5) in cases {
        assert_eq!(episode_key(seed, env, ep), key, "key({seed}, {env}, {ep})");
        let mut r = Rng::new(key, 0);
        assert_eq!([r.next_u32(), r.next_u32(), r.next_u32()], stream0);
        let mut r = Rng::new(key, 5);
        assert_eq!([r.next_u32(), r.next_u32()], stream5);
    }
}

#[test]
fn uniform_keeps_the_top_24_bits() {
    let mut r = Rng::new(episode_key(0, 0, 0), 0);
    assert_eq!(r.uniform() as f64, 0.214_354_693_889_617_92_f64);
    assert_eq!(r.uniform() as f64, 0.000_292_658_805_847_167_97_f64);
}

#[test]
fn draws_differ_across_instances_episodes_and_streams() {
    let first = |s, e, ep, st| Rng::new(episode_key(s, e, ep), st).next_u32();
    let base = first(7, 3, 2, 1);
    assert_ne!(base, first(8, 3, 2, 1));
    assert_ne!(base, first(7, 4, 2, 1));
    assert_ne!(base, first(7, 3, 3, 1));
    assert_ne!(base, first(7, 3, 2, 2));
    // Uniformity: 100k draws of one stream fill 10 bins evenly (chi-square, 9 dof, p ~ 1e-6).
    let mut r = Rng::new(episode_key(1, 1, 1), 1);
    let mut bins = [0u32; 10];
    for _ in 0..100_000 {
        bins[(r.uniform() * 10.0) as usize] += 1;
    }
    let chi2: f64 = bins.iter().map(|&b| (b as f64 - 10_000.0).powi(2) / 10_000.0).sum();
    assert!(chi2 < 40.0, "chi2 = {chi2}, bins {bins:?}");
}
