//! Bounded fuzzing of the variant TOML and of `--set` overrides. A mutated
//! variant either parses into one that passes `check()` and survives a TOML round trip, or
//! fails with an error that names the file (or the `--set` key). Never a panic.
//! Longer run: raise the count `config` is given below and run `cargo test --release -p rayflow-kernels --test fuzz_variant`.

#[path = "../../scenes/fuzz/mutate.rs"]
mod mutate;

use proptest::prelude::*;
use proptest::test_runner::Config;
use rayflow_kernels::config::Variant;

const SEED: &str = include_str!("../../scenes/fuzz/corpus/variant.toml");

/// Keys a user may type after `--set`: real ones, misspelt ones and nonsense paths.
const KEYS: &[&str] = &[
    "integrator",
    "backend",
    "accel",
    "seed",
    "sampler.kind",
    "path.max_depth",
    "path.rr",
    "path.rr_start_depth",
    "cache.gather_rr_start",
    "shadow.rays",
    "pool.paths",
    "pool.gpu_paths",
    "pool.gpu_mib",
    "traversal.scheme",
    "traversal.distribution",
    "traversal.leaf_list",
    "traversal.layout",
    "graph.remove",
    "path",
    "path.max_depth.x",
    "pth.max_depth",
    "",
    ".",
    "a..b",
    "seed.x",
];

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    }
}

fn check_ok(v: &Variant) -> Result<(), TestCaseError> {
    prop_assert!(
        v.check().is_ok(),
        "accepted a variant that fails check(): {v:?}"
    );
    let text = toml::to_string(v).expect("a parsed variant serialises");
    let back = Variant::from_toml(&text, "roundtrip.toml")
        .map_err(|e| TestCaseError::fail(format!("round trip failed: {e}\n{text}")))?;
    prop_assert_eq!(&back.integrator, &v.integrator);
    prop_assert_eq!(&back.path, &v.path);
    prop_assert_eq!(&back.traversal, &v.traversal);
    Ok(())
}

proptest! {
    #![proptest_config(config(400))]

    #[test]
    fn mutated_variant_parses_or_names_the_file(muts in mutate::mutations(6)) {
        let text = mutate::apply(SEED, &muts);
        match Variant::from_toml(&text, "variant.toml") {
            Ok(v) => check_ok(&v)?,
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.contains("variant.toml"), "error names no file: {msg}");
            }
        }
    }

    #[test]
    fn overrides_apply_or_name_the_key(
        sets in proptest::collection::vec(
            (0..KEYS.len(), 0..mutate::HOSTILE_TOKENS.len()), 1..4)
    ) {
        let sets: Vec<String> = sets
            .iter()
            .map(|&(k, v)| format!("{}={}", KEYS[k], mutate::HOSTILE_TOKENS[v]))
            .collect();
        match Variant::default().with_overrides(&sets) {
            Ok(v) => check_ok(&v)?,
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(
                    sets.iter().any(|s| {
                        let key = s.split_once('=').map(|(k, _)| k.trim()).unwrap_or(s);
                        !key.is_empty() && msg.contains(key)
                    }) || msg.contains("--set"),
                    "error names no key of {sets:?}: {msg}"
                );
            }
        }
    }
}

/// A wrong value and an unknown key are reported at their own line.
#[test]
fn value_and_key_errors_name_their_line() {
    let line = SEED
        .lines()
        .position(|l| l.starts_with("max_depth"))
        .unwrap()
        + 1;
    for bad in ["max_depth = \"eight\"", "max_dept = 8"] {
        let text = SEED.replace("max_depth = 8", bad);
        let e = Variant::from_toml(&text, "variant.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains(&format!("variant.toml:{line}:")), "{bad}: {e}");
    }
}
