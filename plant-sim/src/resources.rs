//! What the machine can hold: the checks that refuse a command up front
//! instead of letting an allocation fail in the middle of it.

/// The memory available to a new allocation \[B\] (`MemAvailable` of
/// `/proc/meminfo`), or `None` where that is not known.
pub fn available_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))
        .and_then(|rest| {
            rest.trim()
                .trim_end_matches("kB")
                .trim()
                .parse::<u64>()
                .ok()
        })
        .map(|kib| kib * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn available_memory_is_read_on_linux() {
        if cfg!(target_os = "linux") {
            let b = available_memory_bytes().expect("/proc/meminfo has MemAvailable");
            assert!(b > 1 << 20, "{b} B");
        }
    }
}
