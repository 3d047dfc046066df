//! Replays every saved input under `regressions/<target>/` (and `corpus/<target>/` when
//! `HORIZON_FUZZ_CORPUS=1`) through the fuzz targets' checks, with plain `cargo test`,
//! in strict mode (see `horizon_fuzz::strict`): an input here fails until its bug is fixed.
//! Inputs named `slow-*` are replayed only with `HORIZON_FUZZ_SLOW=1`, and `open-*` (a
//! finding not yet fixed) only with `HORIZON_FUZZ_OPEN=1`.

use std::path::Path;

/// Strict: the known issues that the fuzz targets tolerate fail here until fixed.
fn replay(target: &str, check: fn(&[u8])) {
    horizon_fuzz::set_strict(true);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut dirs = vec![root.join("regressions").join(target)];
    if std::env::var_os("HORIZON_FUZZ_CORPUS").is_some() {
        dirs.push(root.join("corpus").join(target));
    }
    let mut n = 0;
    let mut failed: Vec<String> = Vec::new();
    for dir in dirs {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        let mut files: Vec<_> = entries.flatten().map(|e| e.path()).collect();
        files.sort();
        for f in files.into_iter().filter(|f| f.is_file()) {
            if f.extension().is_some_and(|e| e == "md" || e == "txt") {
                continue;
            }
            // Inputs that are only slow (seconds in release, far longer in debug), and
            // inputs of findings still open (see the README beside them), kept until they
            // are fixed and renamed: replayed on request.
            let name = f.file_name().map(|n| n.to_string_lossy().into_owned());
            let held = [
                ("slow-", "HORIZON_FUZZ_SLOW"),
                ("open-", "HORIZON_FUZZ_OPEN"),
            ]
            .into_iter()
            .find(|(prefix, _)| name.as_deref().is_some_and(|n| n.starts_with(prefix)));
            if let Some((_, var)) = held.filter(|(_, var)| std::env::var_os(var).is_none()) {
                eprintln!("skipping {} (set {var}=1)", f.display());
                continue;
            }
            let data = std::fs::read(&f).unwrap();
            eprintln!("replaying {}", f.display());
            if std::panic::catch_unwind(|| check(&data)).is_err() {
                failed.push(f.display().to_string());
            }
            n += 1;
        }
    }
    eprintln!("{target}: {n} inputs");
    assert!(
        failed.is_empty(),
        "{} of {n} inputs fail: {failed:#?}",
        failed.len()
    );
}

#[test]
fn expr() {
    replay("expr", horizon_fuzz::check_expr);
}

#[test]
fn engine() {
    replay("engine", horizon_fuzz::check_engine);
}

#[test]
fn plot() {
    replay("plot", horizon_fuzz::check_plot);
}
