//! The checkpoint schema (`model::schema`) against the PyTorch reference's own state
//! dicts: for every whole-network golden configuration (tests/golden/net, written by
//! tools/reference from the reference model), the schema of the architecture read off
//! the file lists exactly the file's tensors, with the file's shapes (`mean`, `std` and
//! `num_batches_tracked` aside, which inference does not read).

mod common;

use std::collections::BTreeMap;

use atppnet::model::schema::Schema;
use atppnet::model::Architecture;
use atppnet::tensors::TensorFile;

fn ignored(name: &str) -> bool {
    name == "mean" || name == "std" || name.ends_with("num_batches_tracked")
}

#[test]
fn schema_is_the_reference_state_dict() {
    let dir = common::root().join("tests/golden/net");
    let mut cases = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if !name.ends_with(".weights.safetensors") {
            continue;
        }
        let bytes = common::expand_weights(&path);
        let f = TensorFile::from_bytes(&bytes, &path).unwrap();
        let arch = Architecture::infer(&f).unwrap();
        let want: BTreeMap<String, Vec<usize>> = f
            .names()
            .into_iter()
            .filter(|n| !ignored(n))
            .map(|n| (n.to_string(), f.shape(n).unwrap().to_vec()))
            .collect();
        let got: BTreeMap<String, Vec<usize>> = Schema::of(&arch)
            .tensors()
            .into_iter()
            .map(|t| (t.name, t.shape))
            .collect();
        assert_eq!(got, want, "{name}");
        cases += 1;
    }
    assert!(cases >= 8, "only {cases} golden configurations found");
}
