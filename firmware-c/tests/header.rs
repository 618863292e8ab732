//! `include/gfm.h` is what cbindgen generates from the crate today.
//!
//! `GFM_BLESS=1 cargo test -p gfm-firmware-c --test header` rewrites it.

use std::path::Path;

/// The header cbindgen generates, with the rustdoc escapes of units in
/// brackets (`\[Hz\]`) undone for C readers.
fn generate() -> String {
    let dir = env!("CARGO_MANIFEST_DIR");
    let config = cbindgen::Config::from_file(Path::new(dir).join("cbindgen.toml"))
        .expect("firmware-c/cbindgen.toml");
    let mut out = Vec::new();
    cbindgen::Builder::new()
        .with_crate(dir)
        .with_config(config)
        .generate()
        .expect("cbindgen parses the crate")
        .write(&mut out);
    String::from_utf8(out)
        .expect("cbindgen writes UTF-8")
        .replace("\\[", "[")
        .replace("\\]", "]")
}

#[test]
fn committed_header_is_what_cbindgen_generates() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("include/gfm.h");
    let generated = generate();
    if std::env::var_os("GFM_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("write include/gfm.h");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "firmware-c/include/gfm.h is out of date: run \
         `GFM_BLESS=1 cargo test -p gfm-firmware-c --test header` and commit it"
    );
}
