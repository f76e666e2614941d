//! `--pretrained`: torchvision-layout AlexNet and VGG11-BN feature weights from .pth and safetensors files
//! made by `fixtures/pretrained/make_weights.py`, checked value by value in the saved model.

use crate::util::{Workdir, python, run_python};
use burn::store::{ModuleSnapshot, bridge};
use coldforge::train::arch::Arch;
use coldforge::train::model::Branch;
use coldforge::train::spec::ModelSpec;
use std::collections::HashMap;

/// The script's `value(t, i)`, as the f32 it writes.
fn value(t: u64, i: u64) -> f32 {
    ((((i * 2_654_435_761 + t * 97) % 2001) as f64 - 1000.0) / 100_000.0) as f32
}

/// Every tensor of a run's saved model, by path (enum variants left out, as torchvision names them).
fn saved(wd: &Workdir, run: &str, arch: Arch, input: [usize; 2]) -> HashMap<String, Vec<f32>> {
    let device = coldforge::train::backend::inference();
    let spec = ModelSpec {
        arch,
        head: vec![8, 4],
        input,
        pool: None,
    };
    let mut model = Branch::new(&spec, &device).unwrap();
    coldforge::train::weights::load_model_into(&mut model, &wd.join(run).join("model.bpk"))
        .unwrap();
    model
        .collect(None, None, true)
        .iter()
        .map(|t| {
            (
                t.name.clone(),
                bridge::to_data(t)
                    .unwrap()
                    .convert::<f32>()
                    .try_to_vec()
                    .unwrap(),
            )
        })
        .collect()
}

fn train_with(wd: &Workdir, arch: &str, input: &str, weights: &str, out: &str) -> String {
    wd.ok(&[
        "train",
        "--data",
        "tiny.csv",
        "--arch",
        arch,
        "--input",
        input,
        "--head",
        "8-4",
        "--pretrained",
        weights,
        "--imagenet",
        "--epochs",
        "0",
        "--out",
        out,
    ])
}

/// A workdir with `files` of make_weights.py in `w/`, and `tiny.csv`: a set that names two rooms (no image
/// is read for --epochs 0). None when there is no Python to run the script.
fn weights(files: &[&str]) -> Option<Workdir> {
    let python = python()?;
    let wd = Workdir::new();
    let out = wd.join("w");
    let mut args = vec![out.as_path()];
    args.extend(files.iter().map(std::path::Path::new));
    run_python(&python, "fixtures/pretrained/make_weights.py", &args);
    std::fs::write(
        wd.join("tiny.csv"),
        "key,room,x,y,panorama\nk1,A,0,0,a.png\nk2,B,1,0,b.png\n",
    )
    .unwrap();
    Some(wd)
}

#[test]
fn torchvision_feature_weights_load_from_pth_and_safetensors() {
    let Some(wd) = weights(&["alexnet.pth", "alexnet.safetensors", "vgg11_bn.pth"]) else {
        return;
    };
    for file in ["w/alexnet.pth", "w/alexnet.safetensors"] {
        let run = file.replace(['/', '.'], "-");
        let out = train_with(&wd, "alexnet", "64x64", file, &run);
        assert!(out.contains("10 feature tensors of alexnet"), "{out}");
        assert!(
            out.contains("(1 other tensors of the file not used)"),
            "{out}"
        );
        let tensors = saved(&wd, &run, Arch::Alexnet, [64, 64]);
        // torchvision's features.0, .3, .6, .8, .10 are our layers 0–4; file tensors 2j (weight), 2j+1 (bias).
        for j in 0..5u64 {
            for (k, what) in [(0, "weight"), (1, "bias")] {
                let name = format!("backbone.seq.features.{j}.{what}");
                let v = tensors
                    .get(&name)
                    .unwrap_or_else(|| panic!("{name} in {:?}", tensors.keys()));
                assert!(
                    v.iter()
                        .enumerate()
                        .all(|(i, &x)| x == value(2 * j + k, i as u64)),
                    "{file}: {name}"
                );
            }
        }
    }
    // Batch norm: weight/bias/running stats onto burn's gamma/beta/running_mean/running_var.
    train_with(&wd, "vgg11_bn", "32x32", "w/vgg11_bn.pth", "vgg");
    let tensors = saved(&wd, "vgg", Arch::Vgg11Bn, [32, 32]);
    let (conv, norm) = (
        &tensors["backbone.seq.features.2.weight"],
        &tensors["backbone.seq.features.3.gamma"],
    );
    // The second conv block: file tensors 7 (conv weight) … 9 (bn weight), 12 (running_var).
    assert!(
        conv.iter()
            .enumerate()
            .all(|(i, &x)| x == value(7, i as u64))
    );
    assert!(
        norm.iter()
            .enumerate()
            .all(|(i, &x)| x == value(9, i as u64))
    );
    let var = &tensors["backbone.seq.features.3.running_var"];
    assert!(
        var.iter()
            .enumerate()
            .all(|(i, &x)| x == 1.0 + value(12, i as u64).abs())
    );
    // Weights of another network fail, naming the problem.
    let err = wd.fails(&[
        "train",
        "--data",
        "tiny.csv",
        "--arch",
        "vgg11",
        "--input",
        "32x32",
        "--pretrained",
        "w/alexnet.pth",
        "--epochs",
        "0",
        "--out",
        "wrong",
    ]);
    assert_contains!(err, "cannot load pretrained weights");
    assert_contains!(err, "vgg11");
}

/// torchvision's densenet121 feature tensors in file order (as make_weights.py writes them), each with the
/// path it must land on in the branch; None for `num_batches_tracked`, which burn does not keep.
fn densenet_layout() -> Vec<Option<(String, &'static str)>> {
    let mut out = Vec::new();
    let norm = |out: &mut Vec<Option<(String, &'static str)>>, path: String| {
        for (what, burn) in [
            ("weight", "gamma"),
            ("bias", "beta"),
            ("running_mean", "running_mean"),
            ("running_var", "running_var"),
        ] {
            out.push(Some((format!("{path}.{burn}"), what)));
        }
        out.push(None);
    };
    out.push(Some(("backbone.dense.conv0.weight".into(), "weight")));
    norm(&mut out, "backbone.dense.norm0".into());
    for (b, layers) in [6, 12, 24, 16].into_iter().enumerate() {
        for l in 0..layers {
            let p = format!("backbone.dense.blocks.{b}.{l}");
            norm(&mut out, format!("{p}.norm1"));
            out.push(Some((format!("{p}.conv1.weight"), "weight")));
            norm(&mut out, format!("{p}.norm2"));
            out.push(Some((format!("{p}.conv2.weight"), "weight")));
        }
        if b < 3 {
            norm(&mut out, format!("backbone.dense.transitions.{b}.norm"));
            out.push(Some((
                format!("backbone.dense.transitions.{b}.conv.weight"),
                "weight",
            )));
        }
    }
    norm(&mut out, "backbone.dense.norm5".into());
    out
}

#[test]
fn densenet121_weights_load_value_by_value_under_both_torchvision_namings() {
    let Some(wd) = weights(&["densenet121.safetensors", "densenet121.pth"]) else {
        return;
    };
    let layout = densenet_layout();
    let expected = layout.iter().flatten().count();
    for file in ["w/densenet121.safetensors", "w/densenet121.pth"] {
        let run = file.replace(['/', '.'], "-");
        // Without --imagenet: the normalisation follows --pretrained.
        let out = wd.ok(&[
            "train",
            "--data",
            "tiny.csv",
            "--arch",
            "densenet",
            "--input",
            "32x32",
            "--head",
            "8-4",
            "--pretrained",
            file,
            "--epochs",
            "0",
            "--out",
            &run,
        ]);
        assert_contains!(out, &format!("{expected} feature tensors of densenet"));
        let config: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(wd.join(&run).join("config.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(config["imagenet"], true, "--imagenet follows --pretrained");
        let tensors = saved(&wd, &run, Arch::Densenet, [32, 32]);
        for (t, entry) in layout.iter().enumerate() {
            let Some((path, what)) = entry else { continue };
            let v = tensors
                .get(path)
                .unwrap_or_else(|| panic!("{file}: {path} not in the model"));
            // make_weights.py writes a variance as f32(1 + |v|), computed in f64: within an ulp of ours.
            let ok = |i: usize, x: f32| {
                let v = value(t as u64, i as u64);
                if *what == "running_var" {
                    (x - (1.0 + v.abs())).abs() <= 2e-7
                } else {
                    x == v
                }
            };
            assert!(
                v.iter().enumerate().all(|(i, &x)| ok(i, x)),
                "{file}: {path} (file tensor {t})"
            );
        }
    }
}
