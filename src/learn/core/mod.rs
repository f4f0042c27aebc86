//! What every learner shares below the networks' users: action distributions ([`dist`]),
//! observations as the networks take them ([`obs`]), where the simulator and the learner
//! run and the on-device copies between them ([`device`]), gradient clipping ([`optim`]),
//! running moments ([`stats`]), a second core for a small fused step ([`pair`]) and the
//! [`policy::Policy`] seam that evaluation uses.

pub mod device;
pub mod dist;
pub mod obs;
pub mod optim;
pub mod pair;
pub mod policy;
pub mod seed;
pub mod stats;
