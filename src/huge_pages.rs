//! Transparent huge pages for large plots, on Linux with glibc.
//!
//! A plot at grid 1000 writes about 150 MB of fresh memory, and each 4 KiB page of it
//! costs a page fault when first written: 40,000 of them, over 0.1 s of system time. Half
//! of them are taken while the lines are laid out, on one thread, with the other waiting.
//! Most distributions leave transparent huge pages (2 MiB) to the programs that ask for
//! them (the kernel's mode `madvise`), and glibc asks for them for its large blocks only
//! when its tunable `glibc.malloc.hugetlb=1` is set. It reads its tunables once, as the
//! process starts: so a large plot starts the binary again, once, with the tunable added
//! to the environment. The drawing is the same either way; only the time differs.
//!
//! The restart also keeps freed memory for reuse (`glibc.malloc.trim_threshold`, 4 GiB),
//! unless the user has set that tunable: glibc would give it back to the kernel (trim its
//! heaps) and take it again as fresh pages, to be faulted and cleared again. At grid 1000
//! that leaves 7,500 faults of the 9,000 with huge pages alone. Peak memory grows by 1 to
//! 2 %; all of it is given back when the plot ends.
//!
//! Nothing is done where the tunable is set already (to any value: `GLIBC_TUNABLES=
//! glibc.malloc.hugetlb=0` turns this off), where the kernel gives huge pages to all
//! memory anyway or to none, or for a small plot, whose faults cost less than starting
//! again. If the binary cannot be started again, the plot goes on without.

/// Grid samples from which a plot is started again with huge pages: at 512² they save
/// about 15 ms of system time (5 ms of wall time on two cores), and starting again costs
/// about 1 ms.
pub const SAMPLES: usize = 1 << 18;

/// The glibc tunable that has `malloc` ask the kernel for huge pages for its large blocks.
const TUNABLE: &str = "glibc.malloc.hugetlb";

/// The glibc tunable for how much free memory (bytes) a heap keeps before it is trimmed.
const TRIM: &str = "glibc.malloc.trim_threshold";

/// The trim threshold the restart sets, in bytes: more than any plot frees at once.
const TRIM_BYTES: u64 = (1 << 32) - 1;

/// The value tunable `name` has in `tunables` (a value of `GLIBC_TUNABLES`), if it is set.
fn value_in<'a>(tunables: &'a str, name: &str) -> Option<&'a str> {
    tunables
        .split(':')
        .find_map(|kv| kv.split_once('=').filter(|(k, _)| *k == name))
        .map(|(_, v)| v)
}

/// The value of `GLIBC_TUNABLES` to start again with, given its value now: `None` if
/// [`TUNABLE`] is set already (by an earlier start, or by the user). A trim threshold the
/// user has set is kept.
fn tunables_with_huge_pages(now: Option<&str>) -> Option<String> {
    let now = now.unwrap_or("");
    if value_in(now, TUNABLE).is_some() {
        return None;
    }
    let mut all: Vec<String> = now
        .split(':')
        .filter(|kv| !kv.is_empty())
        .map(String::from)
        .collect();
    all.push(format!("{TUNABLE}=1"));
    if value_in(now, TRIM).is_none() {
        all.push(format!("{TRIM}={TRIM_BYTES}"));
    }
    Some(all.join(":"))
}

/// Whether the kernel gives huge pages only where asked (`[madvise]` is the mode chosen
/// in `enabled`, as `always [madvise] never`).
fn asked_only(enabled: &str) -> bool {
    enabled.split_whitespace().any(|m| m == "[madvise]")
}

/// Whether this run has asked glibc for huge pages, for the statistics.
pub fn asked() -> bool {
    std::env::var("GLIBC_TUNABLES").is_ok_and(|t| value_in(&t, TUNABLE) == Some("1"))
}

/// Starts the binary again with huge pages asked for, with the same arguments, if a plot
/// of `samples` grid samples gains by it; returns only if it does not (or cannot).
/// Called before anything is written.
pub fn restart_for(samples: usize) {
    if samples < SAMPLES {
        return;
    }
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        use std::os::unix::process::CommandExt;
        let now = match std::env::var("GLIBC_TUNABLES") {
            Ok(t) => Some(t),
            Err(std::env::VarError::NotPresent) => None,
            // A value that is not UTF-8 is left as it is.
            Err(std::env::VarError::NotUnicode(_)) => return,
        };
        let Some(tunables) = tunables_with_huge_pages(now.as_deref()) else {
            name_again();
            return;
        };
        let mode = std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled");
        if !mode.is_ok_and(|m| asked_only(&m)) {
            return;
        }
        let mut args = std::env::args_os();
        let Some(arg0) = args.next() else {
            return;
        };
        // `exec` returns only if it failed: the plot then goes on here, as it is.
        let _ = std::process::Command::new("/proc/self/exe")
            .arg0(arg0)
            .args(args)
            .env("GLIBC_TUNABLES", tunables)
            .exec();
    }
}

/// Names the process again after a restart: started through `/proc/self/exe`, it is
/// called `exe`, and `ps`, `top` or `pkill horizon` would not find it by its name. Called
/// before any thread is started (a thread takes its name from the one that starts it).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn name_again() {
    const COMM: &str = "/proc/self/comm";
    if !std::fs::read_to_string(COMM).is_ok_and(|c| c.trim_end() == "exe") {
        return;
    }
    let exe = std::env::current_exe();
    if let Some(name) = exe.as_ref().ok().and_then(|p| p.file_name()) {
        // The kernel keeps the first 15 bytes; failing, the name stays as it was.
        let _ = std::fs::write(COMM, name.as_encoded_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tunables_are_added_once_and_never_override_the_user() {
        let both = "glibc.malloc.hugetlb=1:glibc.malloc.trim_threshold=4294967295";
        assert_eq!(tunables_with_huge_pages(None).as_deref(), Some(both));
        assert_eq!(tunables_with_huge_pages(Some("")).as_deref(), Some(both));
        assert_eq!(
            tunables_with_huge_pages(Some("glibc.malloc.check=3")),
            Some(format!("glibc.malloc.check=3:{both}"))
        );
        // Set already: by the first start, or by the user either way.
        assert_eq!(tunables_with_huge_pages(Some(both)), None);
        assert_eq!(
            tunables_with_huge_pages(Some("glibc.malloc.hugetlb=1")),
            None
        );
        assert_eq!(
            tunables_with_huge_pages(Some("glibc.malloc.check=3:glibc.malloc.hugetlb=0")),
            None
        );
        // The user's own trim threshold stands.
        assert_eq!(
            tunables_with_huge_pages(Some("glibc.malloc.trim_threshold=0")).as_deref(),
            Some("glibc.malloc.trim_threshold=0:glibc.malloc.hugetlb=1")
        );
        // Another tunable whose name starts the same is not this one.
        assert_eq!(
            tunables_with_huge_pages(Some("glibc.malloc.hugetlbx=1")),
            Some(format!("glibc.malloc.hugetlbx=1:{both}"))
        );
    }

    #[test]
    fn only_the_madvise_mode_needs_asking() {
        assert!(asked_only("always [madvise] never\n"));
        assert!(!asked_only("[always] madvise never\n"));
        assert!(!asked_only("always madvise [never]\n"));
        assert!(!asked_only(""));
    }
}
