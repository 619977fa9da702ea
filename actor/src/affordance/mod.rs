//! The actor's side of the affordance maps: intrinsic reward, jump flags, long-term tuples.

pub mod clip;
pub mod jump;
pub mod long_term;
pub mod map;
pub mod rewards;

pub use clip::ClipReward;
pub use jump::{jump_probability, kurtosis, JumpThreshold, Kurtosis, Welford};
pub use long_term::{zoom_crop, zoom_image, GForm, PendingPairs, Resolution, ZoomCrop};
pub use map::Map;
pub use rewards::{intrinsic_reward, Gaussian, RewardForm, RewardGate};
