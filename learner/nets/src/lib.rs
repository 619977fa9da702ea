//! The LS-Imagine networks and their maths (paper §3.3–3.4, reference digest §2, §5.5, §6, §9):
//! the long short-term world model, mixed imagination and the actor-critic, on any tch device.

pub mod agent;
pub mod alloc;
pub mod batch;
pub mod behaviour;
pub mod decoder;
pub mod dist;
pub mod encoder;
pub mod heads;
pub mod imagination;
pub mod layers;
pub mod optim;
pub mod parallel;
pub mod returns;
pub mod rssm;
pub mod toy;
pub mod weights;
pub mod world_model;

pub use agent::{Agent, Metrics, Policy, PolicyInput};
pub use batch::{BatchSlices, TrainBatch};
pub use toy::{SquareWorld, Synthetic};
pub use rssm::LatentState;
