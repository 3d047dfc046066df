//! Decodes a fuzz input and runs its check with timing, for triage:
//! `cargo run --release --example show -- <target> <file>`.

use arbitrary::Unstructured;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (target, file) = (&args[1], &args[2]);
    let data = std::fs::read(file).expect("read input");
    if target == "plot" {
        let scene = horizon_fuzz::plot_scene(&mut Unstructured::new(&data));
        eprintln!("{scene:#?}");
    } else if target == "expr" {
        eprintln!("{:?}", String::from_utf8_lossy(&data));
    } else if target == "engine" {
        eprintln!("{:#?}", horizon_fuzz::engine_lines(&data));
    }
    let t = std::time::Instant::now();
    match target.as_str() {
        "expr" => horizon_fuzz::check_expr(&data),
        "engine" => horizon_fuzz::check_engine(&data),
        "plot" => horizon_fuzz::check_plot(&data),
        _ => panic!("unknown target {target}"),
    }
    eprintln!("ok in {:?}", t.elapsed());
}
