//! With the `turbojpeg` feature, records the system libjpeg-turbo's version (pkg-config), which decides
//! the bytes of the shards' JPEGs and so goes into every dataset's config (image_io::jpeg_encoder_name).
//! Without it, nothing.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=PKG_CONFIG_PATH");
    if std::env::var_os("CARGO_FEATURE_TURBOJPEG").is_none() {
        return;
    }
    let out = std::process::Command::new("pkg-config")
        .args(["--modversion", "libturbojpeg"])
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let version = String::from_utf8_lossy(&o.stdout).trim().to_string();
            println!("cargo:rustc-env=COLDFORGE_LIBJPEG_TURBO_VERSION={version}");
        }
        _ => panic!(
            "the turbojpeg feature needs libjpeg-turbo and pkg-config (`pkg-config --modversion libturbojpeg` failed): Debian: apt-get install libturbojpeg0-dev pkg-config"
        ),
    }
}
