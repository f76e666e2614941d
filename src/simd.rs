//! Which vector extensions the effects and the unwrapper may use. Every such path computes the same
//! integers as the portable code beside it, so outputs do not depend on the CPU; setting the environment
//! variable [`PORTABLE_ENV`] to `1` makes every one of them take the portable path instead, which is how
//! that claim is tested (tests/cli_materialize.rs) and how a user can check it on their own CPU.

use std::sync::OnceLock;

/// The environment variable that forces the portable code paths: `1` forces them, `0` or unset lets
/// each path use what the CPU has. The binary refuses any other value ([`check_env`]).
pub const PORTABLE_ENV: &str = "COLDFORGE_PORTABLE";

/// Whether the portable paths are forced (read once per process).
pub fn portable() -> bool {
    static FORCED: OnceLock<bool> = OnceLock::new();
    *FORCED
        .get_or_init(|| std::env::var(PORTABLE_ENV).is_ok_and(|v| !matches!(v.as_str(), "" | "0")))
}

/// Checks [`PORTABLE_ENV`]'s value.
///
/// # Errors
/// A value other than unset, empty, `0` or `1`, naming the variable and its values.
pub fn check_env() -> crate::Result<()> {
    match std::env::var(PORTABLE_ENV) {
        Err(std::env::VarError::NotPresent) => Ok(()),
        Ok(v) if matches!(v.as_str(), "" | "0" | "1") => Ok(()),
        Ok(v) => Err(crate::Error::invalid(format!(
            "{PORTABLE_ENV}={v}: use 1 (the portable code paths only) or 0 (what the CPU has), or leave it unset"
        ))),
        Err(std::env::VarError::NotUnicode(_)) => Err(crate::Error::invalid(format!(
            "{PORTABLE_ENV} is not valid UTF-8: use 1, 0, or leave it unset"
        ))),
    }
}

/// Whether AVX-512 F and BW may be used: the CPU has them and the portable paths are not forced.
#[cfg(target_arch = "x86_64")]
pub fn avx512bw() -> bool {
    !portable()
        && std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512bw")
}

/// Whether AVX-512 F, BW and VBMI2 (its compress instructions) may be used: the CPU has them and the
/// portable paths are not forced.
#[cfg(target_arch = "x86_64")]
pub fn avx512vbmi2() -> bool {
    avx512bw() && std::arch::is_x86_feature_detected!("avx512vbmi2")
}

/// Whether AVX2 may be used: the CPU has it and the portable paths are not forced.
#[cfg(target_arch = "x86_64")]
pub fn avx2() -> bool {
    !portable() && std::arch::is_x86_feature_detected!("avx2")
}

/// Whether SSE4.1 may be used: the CPU has it and the portable paths are not forced.
#[cfg(target_arch = "x86_64")]
pub fn sse41() -> bool {
    !portable() && std::arch::is_x86_feature_detected!("sse4.1")
}

/// Whether AVX2 with BMI1, BMI2 and LZCNT may be used (every AVX2 CPU from Intel and AMD has them):
/// the CPU has them and the portable paths are not forced.
#[cfg(target_arch = "x86_64")]
pub fn avx2_bmi2() -> bool {
    avx2()
        && std::arch::is_x86_feature_detected!("bmi1")
        && std::arch::is_x86_feature_detected!("bmi2")
        && std::arch::is_x86_feature_detected!("lzcnt")
}
