//! `gpugym envs`: every registered env with its spaces.

use anyhow::Result;
use gpugym::EnvConfig;
use gpugym::envs::REGISTRY;

pub fn run(json: bool) -> Result<()> {
    for info in REGISTRY {
        let env = gpugym::sim::make_cpu(&EnvConfig::new(info.name)?, 1, 0)?;
        let space = env.action_space().describe();
        if json {
            let v = serde_json::json!({"env": info.name, "obs": info.default_obs, "obs_dim": env.obs_dim(), "pixels": [4, 64, 64], "action_space": space, "max_episode_steps": env.max_episode_steps(), "metric": env.metric_name(), "summary": info.summary});
            println!("{v}");
        } else {
            println!(
                "{:<13} obs: state ({}) | pixels (4, 64, 64)   actions: {:<22} limit: {:>5}   {}",
                info.name,
                env.obs_dim(),
                space,
                env.max_episode_steps(),
                info.summary
            );
        }
    }
    Ok(())
}
