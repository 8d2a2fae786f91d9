//! The fuzz runner in CI: a smoke count of every target (the run at scale is out of CI,
//! see `taut_bench::fuzz`).

use taut_bench::fuzz;

/// Contract: every decoder of outside input answers mutated and arbitrary input
/// without panicking, and every target has a real corpus to mutate. A regression: a
/// decoder that indexes past a length field, or a corpus that silently became empty
/// (the target then fuzzes noise only).
#[test]
fn every_decoder_survives_a_smoke_run_of_mutated_input() {
    std::panic::set_hook(Box::new(|_| {}));
    let targets = fuzz::targets();
    assert!(targets.len() >= 9, "{} targets", targets.len());
    let mut failed = Vec::new();
    for t in &targets {
        assert!(
            t.corpus.iter().all(|c| !c.is_empty()) && !t.corpus.is_empty(),
            "{}: an empty corpus",
            t.name
        );
        let o = fuzz::run(t, 1500, 7);
        assert_eq!(o.cases, 1500);
        if o.panic_count > 0 {
            failed.push(format!(
                "{}: {} panics, first: {:?}",
                t.name,
                o.panic_count,
                o.panics.first().map(|p| &p.1)
            ));
        }
    }
    let _ = std::panic::take_hook();
    assert!(failed.is_empty(), "{failed:#?}");
}

/// Contract: a seed names its cases, so a failure can be rerun. A regression: cases
/// drawn from the clock.
#[test]
fn the_same_seed_makes_the_same_cases() {
    let targets = fuzz::targets();
    let t = &targets[0];
    let draw = |seed| {
        let mut r = fuzz::Rng::new(seed);
        (0..50).map(|_| fuzz::mutate(t, &mut r)).collect::<Vec<_>>()
    };
    assert_eq!(draw(3), draw(3));
    assert_ne!(draw(3), draw(4));
}
