use crate::error::WorldError;

/// World size, camera and episode settings. `Default` matches the reference: a 192×192×48 world,
/// frames of 160×256 (MineDojo) with a 70° *vertical* field of view (Minecraft's convention), and a
/// 64×64 agent observation downsampled from the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldConfig {
    pub size_x: usize,
    pub size_z: usize,
    pub height: usize,
    pub render_width: usize,
    pub render_height: usize,
    pub obs_width: usize,
    pub obs_height: usize,
    /// Vertical field of view in degrees.
    pub fov_deg: f32,
    /// Width/height of the view frustum. `None` = render_width/render_height (square pixels).
    /// Rendering 64×64 with `Some(1.6)` shows what a 256×160 frame shows, at a fraction of the cost.
    pub aspect: Option<f32>,
    /// Overrides the task's max steps.
    pub max_steps: Option<u32>,
    /// Rays stop (and fog is complete) at this distance in blocks.
    pub view_distance: f32,
    /// When false, `step` skips rendering (physics-only, for fast scripted tests); `obs()` keeps
    /// the last rendered frame.
    pub render: bool,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            size_x: 192,
            size_z: 192,
            height: 48,
            render_width: 256,
            render_height: 160,
            obs_width: 64,
            obs_height: 64,
            fov_deg: 70.0,
            aspect: None,
            max_steps: None,
            view_distance: 48.0,
            render: true,
        }
    }
}

/// Limits keep memory bounded (a frame of 4096×4096 is 100 MB with depth) and the world
/// generator sane (terrain needs room above and below sea level).
pub const MAX_PIXELS_SIDE: usize = 4096;
pub const MIN_WORLD_XZ: usize = 64;
pub const MAX_WORLD_XZ: usize = 2048;
pub const MIN_HEIGHT: usize = 32;
pub const MAX_HEIGHT: usize = 256;

impl WorldConfig {
    /// A config that renders the agent's observation directly (no downsampling), with the
    /// frustum of the default 256×160 frame.
    pub fn fast(obs: usize) -> Self {
        WorldConfig {
            render_width: obs,
            render_height: obs,
            obs_width: obs,
            obs_height: obs,
            aspect: Some(256.0 / 160.0),
            ..Default::default()
        }
    }

    pub fn validate(&self) -> Result<(), WorldError> {
        let side = |field, v: usize, lo: usize, hi: usize| {
            if v < lo || v > hi {
                Err(WorldError::bad_config(field, v, format!("must be in {lo}..={hi}")))
            } else {
                Ok(())
            }
        };
        side("size_x", self.size_x, MIN_WORLD_XZ, MAX_WORLD_XZ)?;
        side("size_z", self.size_z, MIN_WORLD_XZ, MAX_WORLD_XZ)?;
        side("height", self.height, MIN_HEIGHT, MAX_HEIGHT)?;
        side("render_width", self.render_width, 1, MAX_PIXELS_SIDE)?;
        side("render_height", self.render_height, 1, MAX_PIXELS_SIDE)?;
        side("obs_width", self.obs_width, 1, MAX_PIXELS_SIDE)?;
        side("obs_height", self.obs_height, 1, MAX_PIXELS_SIDE)?;
        if !(self.fov_deg.is_finite() && self.fov_deg >= 10.0 && self.fov_deg <= 150.0) {
            return Err(WorldError::bad_config("fov_deg", self.fov_deg, "must be in 10..=150 degrees"));
        }
        if let Some(a) = self.aspect {
            if !(a.is_finite() && (0.1..=10.0).contains(&a)) {
                return Err(WorldError::bad_config("aspect", a, "must be None or in 0.1..=10"));
            }
        }
        if self.max_steps == Some(0) {
            return Err(WorldError::bad_config("max_steps", 0, "must be None or at least 1"));
        }
        if !(self.view_distance.is_finite() && self.view_distance >= 4.0 && self.view_distance <= 512.0) {
            return Err(WorldError::bad_config("view_distance", self.view_distance, "must be in 4..=512 blocks"));
        }
        Ok(())
    }

    pub fn frustum_aspect(&self) -> f32 {
        self.aspect.unwrap_or(self.render_width as f32 / self.render_height as f32)
    }
}
