//! `coldforge demo`: runs what exists, and reuses finished stages.

use crate::util::Workdir;

#[test]
fn demo_runs_and_reuses_its_building() {
    let wd = Workdir::new();
    let out = wd.ok(&["demo", "--out", "d", "--scale", "0.002"]);
    assert_contains!(out, "stage synth");
    assert!(wd.join("d/building/synth.json").is_file());
    assert!(
        wd.join("d/building/cold-freiburg/part_a/seq2_cloudy3/localization/places.lst")
            .is_file()
    );
    let again = wd.ok(&["demo", "--out", "d", "--scale", "0.002"]);
    assert_contains!(again, "reusing");
    let fresh = wd.ok(&["demo", "--out", "d", "--scale", "0.002", "--fresh"]);
    assert_contains!(fresh, "rendering");
}
