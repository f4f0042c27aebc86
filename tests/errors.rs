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
