//! With the `mujoco` feature, the MuJoCo agreement tests find libmujoco where mujoco-rs linked
//! it (MUJOCO_DYNAMIC_LINK_DIR, set by .cargo/config.toml): an rpath on the test binaries.
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_some()
        && let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR")
    {
        println!("cargo::rustc-link-arg-tests=-Wl,-rpath,{dir}");
    }
}
