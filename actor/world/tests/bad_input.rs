mod common;

use std::str::FromStr;
use world::{Action, Env, TaskKind, WorldConfig, WorldError, NUM_ACTIONS};

#[test]
fn unknown_task_lists_allowed_names() {
    let err = TaskKind::from_str("diamond").unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, WorldError::UnknownTask { .. }));
    assert!(msg.contains("diamond"), "{msg}");
    for name in ["log", "water", "sand", "wool", "iron"] {
        assert!(msg.contains(name), "{msg}");
    }
    assert_eq!(TaskKind::from_str("Wool").unwrap(), TaskKind::Wool);
}

#[test]
fn out_of_range_action_is_an_error_not_a_panic() {
    let mut env = common::env(TaskKind::Log, common::headless());
    for bad in [NUM_ACTIONS, 13, 255, usize::MAX] {
        let err = env.step(bad).unwrap_err();
        assert_eq!(err, WorldError::InvalidAction { action: bad });
        assert!(err.to_string().contains(&bad.to_string()));
        assert!(Action::try_from(bad).is_err());
    }
    // The env is still usable.
    assert!(env.step(0).is_ok());
    assert_eq!(Action::try_from(11).unwrap(), Action::Use);
}

#[test]
fn bad_resolution_and_config_values_are_errors() {
    let cases: Vec<(&str, WorldConfig)> = vec![
        ("render_width", WorldConfig { render_width: 0, ..Default::default() }),
        ("render_height", WorldConfig { render_height: 0, ..Default::default() }),
        ("render_width", WorldConfig { render_width: 100_000, ..Default::default() }),
        ("obs_width", WorldConfig { obs_width: 0, ..Default::default() }),
        ("obs_height", WorldConfig { obs_height: 1 << 20, ..Default::default() }),
        ("fov_deg", WorldConfig { fov_deg: 0.0, ..Default::default() }),
        ("fov_deg", WorldConfig { fov_deg: f32::NAN, ..Default::default() }),
        ("size_x", WorldConfig { size_x: 3, ..Default::default() }),
        ("height", WorldConfig { height: 10_000, ..Default::default() }),
        ("max_steps", WorldConfig { max_steps: Some(0), ..Default::default() }),
        ("view_distance", WorldConfig { view_distance: -1.0, ..Default::default() }),
        ("aspect", WorldConfig { aspect: Some(0.0), ..Default::default() }),
    ];
    for (field, cfg) in cases {
        let err = Env::new(TaskKind::Log, cfg).err().expect("must be rejected");
        let msg = err.to_string();
        assert!(matches!(err, WorldError::BadConfig { field: f, .. } if f == field), "{field}: {msg}");
        assert!(msg.contains(field) && msg.contains("must be"), "{msg}");
    }
    assert!(WorldConfig::default().validate().is_ok());
}

#[test]
fn step_after_done_is_an_error() {
    let mut env = common::env(TaskKind::Log, WorldConfig { max_steps: Some(3), ..common::headless() });
    for _ in 0..3 {
        env.step(0).unwrap();
    }
    assert!(env.is_done());
    assert_eq!(env.step(0).unwrap_err(), WorldError::EpisodeOver);
    env.reset(1);
    assert!(env.step(0).is_ok());
}

#[test]
fn timeout_sets_done_and_info() {
    let mut env = common::env(TaskKind::Iron, WorldConfig { max_steps: Some(5), ..common::headless() });
    let mut last = None;
    for _ in 0..5 {
        last = Some(env.step(0).unwrap());
    }
    let out = last.unwrap();
    assert!(out.done && out.info.timeout && !out.info.success);
    assert_eq!(out.info.step, 5);
    assert_eq!(out.info.task, TaskKind::Iron);
    assert_eq!(out.reward, 0.0);
}
