pub fn version() -> &'static str { mujoco_rs::mujoco_version() }
#[test]
fn v() { assert_eq!(version(), "3.17.0"); }
