//! The `.pth` importer: `pth::parse_state_dict` (zip container + pickle machine) and
//! `import::import` (names, shapes, transposes).
//!
//! Input byte 0 picks the layer (`% 3`):
//! - 0: the rest is the checkpoint file;
//! - 1: the rest is `data.pkl`, wrapped here in a well-formed torch zip with storages `0`..`3`
//!   (a fuzzed zip rarely passes its CRC checks, so this reaches the pickle machine directly);
//! - 2: a valid state dict (byte 1 picks predictor / siMLPe / classifier) edited by 3-byte
//!   `(op, tensor, value)` records — drop, reshape, rename, add a tensor — then imported.
//!
//! Checked: no panic; every imported model exports back (transposed to PyTorch's layout) to
//! exactly the tensors it was imported from, except the temporal biases the importer drops.

#![no_main]

use std::collections::BTreeMap;
use std::sync::OnceLock;

use intentmotion_fuzz::{
    NamedTensor, Seeds, checkpoint, classifier_tensors, install_seeds, predictor_tensors, random_classifier,
    random_predictor, shared_dir, state_dict_pickle, torch_zip,
};
use intentmotion_trainer::import::{ImportedModel, import};
use intentmotion_trainer::pth::{StateDict, Tensor, parse_state_dict};
use libfuzzer_sys::fuzz_target;

/// The three valid state dicts, as parse_state_dict returns them (no `module.` prefix).
fn bases() -> &'static [Vec<NamedTensor>; 3] {
    static BASES: OnceLock<[Vec<NamedTensor>; 3]> = OnceLock::new();
    BASES.get_or_init(|| {
        [
            predictor_tensors(&random_predictor(11, true), ""),
            predictor_tensors(&random_predictor(12, false), ""),
            classifier_tensors(&random_classifier(13)),
        ]
    })
}

fn seeds() -> Seeds {
    let mut seeds = Seeds::new();
    let full = [
        ("predictor", predictor_tensors(&random_predictor(21, true), "module.")),
        ("simlpe", predictor_tensors(&random_predictor(22, false), "")),
        ("classifier", classifier_tensors(&random_classifier(23))),
    ];
    for (name, tensors) in &full {
        seeds.push((format!("full-{name}"), [&[0u8][..], &checkpoint(tensors)].concat()));
    }
    let tiny: Vec<NamedTensor> = vec![
        ("motion_int.weight".into(), vec![2, 27], (0..54).map(|i| i as f32 * 0.5).collect()),
        ("motion_fc_in.bias".into(), vec![27], vec![1.0; 27]),
    ];
    seeds.push(("tiny".into(), [&[0u8][..], &checkpoint(&tiny)].concat()));
    seeds.push(("tiny-pickle".into(), [&[1u8][..], &state_dict_pickle(&tiny)].concat()));
    for (i, name) in ["predictor", "simlpe", "classifier"].iter().enumerate() {
        seeds.push((format!("edit-{name}"), vec![2, i as u8]));
        seeds.push((format!("edit-drop-{name}"), vec![2, i as u8, 0, 5, 0]));
        seeds.push((format!("edit-reshape-{name}"), vec![2, i as u8, 1, 0, 26]));
    }
    if let Some(shared) = shared_dir() {
        for name in ["best_model.pth", "classifier_best.pth"] {
            if let Ok(bytes) = std::fs::read(shared.join("checkpoints").join(name)) {
                seeds.push((format!("shared-{name}"), [&[0u8][..], &bytes].concat()));
            }
        }
    }
    seeds
}

/// The storages mode 1 wraps a fuzzed pickle with: ramps of 54, 27, 2500 and 1 floats.
fn storages() -> &'static [(String, Vec<u8>)] {
    static STORAGES: OnceLock<Vec<(String, Vec<u8>)>> = OnceLock::new();
    STORAGES.get_or_init(|| {
        [54usize, 27, 2500, 1]
            .iter()
            .enumerate()
            .map(|(key, &n)| (key.to_string(), (0..n).flat_map(|i| (i as f32 * 0.25 - 3.0).to_le_bytes()).collect()))
            .collect()
    })
}

fn state_dict(tensors: &[NamedTensor]) -> StateDict {
    let tensors =
        tensors.iter().map(|(name, shape, data)| (name.clone(), Tensor { shape: shape.clone(), data: data.clone() }));
    StateDict { tensors: tensors.collect() }
}

/// Imports `sd`; an imported model must export back to `sd` (temporal biases aside).
fn import_and_check(sd: StateDict) {
    let source = sd.clone();
    let Ok(model) = import(sd) else {
        return;
    };
    let exported = match &model {
        ImportedModel::Predictor(w) => predictor_tensors(w, ""),
        ImportedModel::Classifier(w) => classifier_tensors(w),
    };
    let mut exported: BTreeMap<String, Tensor> =
        exported.into_iter().map(|(name, shape, data)| (name, Tensor { shape, data })).collect();
    let mut source = source.tensors;
    source.retain(|name, _| !name.ends_with(".fc0.fc.bias"));
    exported.retain(|name, _| !name.ends_with(".fc0.fc.bias"));
    assert_eq!(source.keys().collect::<Vec<_>>(), exported.keys().collect::<Vec<_>>(), "imported names");
    for (name, tensor) in &source {
        let back = &exported[name];
        assert_eq!(tensor.shape, back.shape, "{name}");
        let same = tensor.data.iter().zip(&back.data).all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same && tensor.data.len() == back.data.len(), "{name}: values changed on import");
    }
}

fn edit(which: u8, edits: &[u8]) -> StateDict {
    let mut tensors = bases()[usize::from(which) % 3].clone();
    for e in edits.chunks_exact(3) {
        let (op, value) = (e[0], e[2]);
        if tensors.is_empty() {
            break;
        }
        let index = usize::from(e[1]) % tensors.len();
        match op % 4 {
            0 => {
                tensors.remove(index);
            }
            1 => {
                // Reshape: one dimension becomes `value`, the data follows.
                let (_, shape, data) = &mut tensors[index];
                let mut reshaped = shape.clone();
                if let Some(dim) = reshaped.get_mut(usize::from(op >> 2) % shape.len().max(1)) {
                    *dim = usize::from(value);
                } else {
                    reshaped.push(usize::from(value));
                }
                let numel: usize = reshaped.iter().product();
                if numel <= 10_000 {
                    // (larger ones only slow the executions down; sizes are checked against the model's anyway)
                    *shape = reshaped;
                    data.resize(numel, 0.5);
                }
            }
            2 => {
                let (name, _, _) = &mut tensors[index];
                match value % 3 {
                    0 => name.insert_str(0, "module."),
                    1 => name.push('x'),
                    _ => name.truncate(name.len().saturating_sub(1)),
                }
            }
            _ => {
                let (name, shape, data) = tensors[index].clone();
                tensors.push((format!("{name}.{value}"), shape, data));
            }
        }
    }
    let mut sd = state_dict(&[]);
    for (name, shape, data) in tensors {
        sd.tensors.insert(name, Tensor { shape, data });
    }
    sd
}

fuzz_target!(init: install_seeds(seeds), |data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    match mode % 3 {
        0 => {
            if let Ok(sd) = parse_state_dict(rest) {
                import_and_check(sd);
            }
        }
        1 => {
            if let Ok(sd) = parse_state_dict(&torch_zip(rest, storages())) {
                import_and_check(sd);
            }
        }
        _ => {
            let Some((&which, edits)) = rest.split_first() else {
                return;
            };
            import_and_check(edit(which, edits));
        }
    }
});
