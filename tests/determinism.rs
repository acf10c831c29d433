//! Determinism: the same seed gives a bit-identical image on the CPU, whatever the thread
//! count; another seed gives another image.

mod common;

fn render_with_threads(threads: usize, seed: u64) -> Vec<[f32; 3]> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let seed_set = format!("seed={seed}");
        // A small pool forces several batches and interleaves pixels' samples across them.
        let r = common::render_scene(
            "cornell-teapot",
            &[&seed_set, "pool.paths=3000"],
            Some((48, 40)),
            6,
        );
        common::image(&r).data
    })
}

#[test]
fn same_seed_is_bit_identical_across_thread_counts() {
    let a = render_with_threads(1, 7);
    let b = render_with_threads(2, 7);
    let c = render_with_threads(5, 7);
    let bits = |v: &Vec<[f32; 3]>| {
        v.iter()
            .flat_map(|p| p.map(f32::to_bits))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b), "1 vs 2 threads differ");
    assert_eq!(bits(&a), bits(&c), "1 vs 5 threads differ");
    let d = render_with_threads(2, 8);
    assert_ne!(
        bits(&a),
        bits(&d),
        "a different seed must give a different image"
    );
}
