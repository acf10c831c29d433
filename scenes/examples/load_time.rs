//! Time `load_scene` on the given specs: `cargo run --release -p rayflow-scenes --example load_time -- SPEC...`.
//! Prints wall time and this process's CPU time (the latter is steadier on a busy machine).

fn cpu_seconds() -> f64 {
    // utime + stime from /proc/self/stat (clock ticks, 100 Hz on Linux); 0 elsewhere.
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let after = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

fn main() {
    for spec in std::env::args().skip(1) {
        let mut best = (f64::MAX, f64::MAX);
        for _ in 0..3 {
            let (w, c) = (std::time::Instant::now(), cpu_seconds());
            let s = rayflow_scenes::load_scene(&spec).unwrap_or_else(|e| panic!("{e}"));
            let t = (w.elapsed().as_secs_f64(), cpu_seconds() - c);
            best = (best.0.min(t.0), best.1.min(t.1));
            std::hint::black_box(s);
        }
        println!(
            "{spec}: best of 3: wall {:.3} s, cpu {:.2} s",
            best.0, best.1
        );
    }
}
