// mujoco-rs links libmujoco.so but sets no rpath; give our binaries, tests and benches one
// so they run without LD_LIBRARY_PATH (the directory comes from .cargo/config.toml).
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
