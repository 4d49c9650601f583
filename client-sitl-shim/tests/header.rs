//! The checked-in C header is what cbindgen generates from the current Rust definitions.

use std::path::Path;

#[test]
fn checked_in_header_is_a_fresh_generation() {
    let crate_dir = env!("CARGO_MANIFEST_DIR");
    let config = cbindgen::Config::from_file(Path::new(crate_dir).join("cbindgen.toml"))
        .expect("cbindgen.toml parses");
    let bindings = cbindgen::Builder::new()
        .with_crate(crate_dir)
        .with_config(config)
        .generate()
        .expect("cbindgen generates the header");
    let mut fresh = Vec::new();
    bindings.write(&mut fresh);
    let path = Path::new(crate_dir).join("include/sitl_shim.h");
    if std::env::var_os("UPDATE_HEADER").is_some() {
        std::fs::write(&path, &fresh).unwrap();
    }
    let checked_in = std::fs::read(&path).unwrap_or_default();
    assert!(
        checked_in == fresh,
        "include/sitl_shim.h is stale: run `UPDATE_HEADER=1 cargo test -p client-sitl-shim --test header`"
    );
}
