//! Bad input gets an error that names the field or value and what was expected.

use gpugym::envs::Env;
use gpugym::envs::cartpole::CartPole;
use gpugym::envs::moon::Moon;
use gpugym::sim::make_cpu;
use gpugym::{EnvConfig, Error};

fn msg<T>(r: Result<T, Error>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn config_errors_name_the_key() {
    let m = msg(
        EnvConfig::from_toml("env = \"cartpole\"\n[params]\ngravityy = 9.8\n").and_then(|c| c.params::<CartPole>())
    );
    assert!(m.contains("params.gravityy") && m.contains("gravity"), "{m}");

    let m = msg(EnvConfig::from_toml("env = \"cartpole\"\n[params]\ngravity = \"strong\"\n")
        .and_then(|c| c.params::<CartPole>()));
    assert!(m.contains("gravity") || m.contains("f32"), "{m}");

    let m =
        msg(EnvConfig::from_toml("env = \"cartpole\"\n[params]\nmasscart = -1.0\n")
            .and_then(|c| c.params::<CartPole>()));
    assert!(m.contains("params.masscart") && m.contains("> 0"), "{m}");

    let m = msg(EnvConfig::from_toml("env = \"cartpole\"\nobss = \"state\"\n"));
    assert!(m.contains("obss"), "{m}");

    let m = msg(EnvConfig::from_toml("env = \"cartpol\"\n"));
    assert!(m.contains("cartpol") && m.contains("cartpole"), "{m}");

    let mut c = EnvConfig::new("moon").unwrap();
    c.set("preset=nope").unwrap();
    let m = msg(c.params::<Moon>());
    assert!(m.contains("preset") && m.contains("nope"), "{m}");

    let mut c = EnvConfig::new("moon").unwrap();
    let m = msg(c.set("obs=voxels"));
    assert!(m.contains("obs") && m.contains("pixels"), "{m}");

    let mut c = EnvConfig::new("moon").unwrap();
    c.set("action_mode=sideways").unwrap();
    let m = msg(c.params::<Moon>());
    assert!(m.contains("sideways") || m.contains("action_mode"), "{m}");

    let m = msg(make_cpu(&EnvConfig::new("cartpole").unwrap(), 0, 0).map(|_| ()));
    assert!(m.contains("num_envs"), "{m}");
}

#[test]
fn every_shipped_config_loads_and_validates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/envs");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let cfg = EnvConfig::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        make_cpu(&cfg, 2, 0).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(path.file_stem().unwrap().to_str().unwrap(), cfg.env, "config file name = env name");
        // The documented values are the defaults: the file cannot drift from the code.
        gpugym::with_env!(cfg.env.as_str(), E => {
            let file = toml::Table::try_from(cfg.params::<E>().unwrap()).unwrap();
            let code = toml::Table::try_from(E::preset("default").unwrap()).unwrap();
            assert_eq!(file, code, "{} differs from the defaults", path.display());
        })
        .unwrap();
        seen += 1;
    }
    assert_eq!(seen, gpugym::envs::REGISTRY.len(), "one config per env");
}

#[test]
fn action_errors_name_the_instance_and_leave_the_batch_untouched() {
    let mut env = make_cpu(&EnvConfig::new("cartpole").unwrap(), 4, 0).unwrap();
    let before = env.obs().to_vec();
    let m = msg(env.step(&[0.0, 1.0, 0.0]));
    assert!(m.contains("actions") && m.contains("[4, 1]") && m.contains("got 3"), "{m}");
    let m = msg(env.step(&[0.0, 1.0, 2.0, 0.0]));
    assert!(m.contains("instance 2") && m.contains("Discrete(2)"), "{m}");
    let m = msg(env.step(&[0.0, 0.5, 1.0, 0.0]));
    assert!(m.contains("instance 1"), "{m}");
    let m = msg(env.step(&[f32::NAN, 0.0, 1.0, 0.0]));
    assert!(m.contains("instance 0") && m.contains("NaN"), "{m}");
    assert_eq!(env.obs(), before.as_slice(), "a refused step changes nothing");

    let mut env = make_cpu(&EnvConfig::new("moon").unwrap(), 2, 0).unwrap();
    let m = msg(env.step(&[0.0, 0.0, 0.0, 0.0, f32::NAN, 0.0]));
    assert!(m.contains("instance 1 component 1") && m.contains("NaN"), "{m}");
    let m = msg(env.step(&[0.0, 0.0, 1.5, 0.0, 0.0, 0.0]));
    assert!(m.contains("instance 0 component 2") && m.contains("[-1, 1]"), "{m}");
    let m = msg(env.step_discrete(&[1, 2]));
    assert!(m.contains("continuous"), "{m}");
}

#[test]
fn oracle_errors_name_the_field() {
    use gpugym::oracle::parse;
    let p = Default::default();
    let m = msg(parse::<CartPole>(r#"{"state": {"x": 0.1, "angle": 0.0}, "action": 1}"#, &p).map(|_| ()));
    assert!(m.contains("`angle`") && m.contains("theta_dot"), "{m}");
    let m = msg(parse::<CartPole>(r#"{"state": {"x": "left"}, "action": 1}"#, &p).map(|_| ()));
    assert!(m.contains("state.x"), "{m}");
    let m = msg(parse::<CartPole>(r#"{"state": {}, "action": "NaN"}"#, &p).map(|_| ()));
    assert!(m.contains("NaN"), "{m}");
    let m = msg(parse::<CartPole>(r#"{"state": {}}"#, &p).map(|_| ()));
    assert!(m.contains("action") && m.contains("Discrete(2)"), "{m}");
    let m = msg(parse::<CartPole>(r#"{"state": {}, "action": [1, 0]}"#, &p).map(|_| ()));
    assert!(m.contains("action") && m.contains("1 number"), "{m}");
    let m = msg(parse::<CartPole>(r#"{"state": {}, "action": 1, "sede": 3}"#, &p).map(|_| ()));
    assert!(m.contains("sede"), "{m}");
}

#[test]
fn track_files_that_cannot_be_driven_are_errors_naming_the_file_and_the_problem() {
    use gpugym::envs::racecar::RaceCar;
    let dir = std::env::temp_dir().join(format!("gpugym-tracks-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let params = |track: &str| {
        let mut c = EnvConfig::new("racecar").unwrap();
        c.set(&format!("track={track}")).unwrap();
        c.params::<RaceCar>()
    };
    let file = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let ring = |n: usize, r: f32| {
        let pts: Vec<String> = (0..n)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / n as f32;
                format!("[{}, {}]", r * a.cos(), r * a.sin())
            })
            .collect();
        format!("points = [{}]", pts.join(", "))
    };
    // A good file drives.
    let good = file("good.toml", &format!("width = 20.0\n{}\n", ring(24, 150.0)));
    assert_eq!(params(&good).unwrap().track.len(), 24);
    let cases: [(&str, Option<String>, &str); 5] = [
        ("missing.toml", None, "cannot be read"),
        ("garbage.toml", Some("width = = 3\n".into()), "garbage.toml"),
        ("two.toml", Some("width = 20.0\npoints = [[0, 0], [10, 0]]\n".into()), "2 points"),
        ("flat.toml", Some(format!("width = 0.0\n{}\n", ring(24, 150.0))), "width = 0"),
        ("typo.toml", Some("widht = 20.0\npoints = [[0, 0], [10, 0], [0, 10]]\n".into()), "widht"),
    ];
    for (name, text, want) in cases {
        let path = match text {
            Some(t) => file(name, &t),
            None => dir.join(name).to_str().unwrap().to_string(),
        };
        let m = msg(params(&path));
        assert!(m.contains(name) && m.contains(want), "{name}: {m}");
    }
    // A centre line that crosses itself (Gerono's lemniscate, a figure eight).
    let eight: Vec<String> = (0..32)
        .map(|k| {
            let t = (k as f32 + 0.5) * std::f32::consts::TAU / 32.0;
            format!("[{}, {}]", 200.0 * t.cos(), 200.0 * t.sin() * t.cos())
        })
        .collect();
    let path = file("eight.toml", &format!("width = 4.0\npoints = [{}]\n", eight.join(", ")));
    let m = msg(params(&path));
    assert!(m.contains("eight.toml") && m.contains("crosses itself"), "{m}");
    // A name that is neither built in nor a file.
    let m = msg(params("oval"));
    assert!(m.contains("oval") && m.contains("train"), "{m}");
    // Ray counts and angles out of range name the key.
    let mut c = EnvConfig::new("racecar").unwrap();
    c.set("ray_angles=[0, 10, 20, 30, 40, 50, 60]").unwrap();
    let m = msg(c.params::<RaceCar>());
    assert!(m.contains("params.ray_angles") && m.contains("1 to 6"), "{m}");
    let mut c = EnvConfig::new("racecar").unwrap();
    c.set("ray_angles=[0, 270]").unwrap();
    let m = msg(c.params::<RaceCar>());
    assert!(m.contains("params.ray_angles") && m.contains("270"), "{m}");
    std::fs::remove_dir_all(&dir).unwrap();
}
