//! Every input the fuzzers kept (`fuzz/corpus/<target>/`, committed), replayed through the
//! same bodies the cargo-fuzz targets run (`fuzz/bodies.rs`): an input that once crashed
//! stays a regression, and CI runs them all without the fuzzer.

#[path = "../../fuzz/bodies.rs"]
mod bodies;

#[test]
fn every_kept_fuzz_input_is_read_or_refused_without_a_panic() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    let mut replayed = 0;
    for (target, body) in bodies::TARGETS {
        let dir = root.join(target);
        let mut inputs: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        inputs.sort();
        assert!(!inputs.is_empty(), "{target}: no corpus");
        for input in inputs {
            let data = std::fs::read(&input).unwrap();
            let outcome = std::panic::catch_unwind(|| body(&data));
            assert!(outcome.is_ok(), "{target}: {} panicked", input.display());
            replayed += 1;
        }
    }
    eprintln!("{replayed} fuzz inputs replayed");
}
