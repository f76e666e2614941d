//! One function per fuzz target: feed bytes from outside to a parser of coldforge's, exactly as the
//! product reads them, format every error as a user would see it, and check the properties the formats
//! promise (text and JSON forms convert both ways, names round-trip). A panic anywhere is a bug.
//!
//! Shared by the cargo-fuzz targets (`tests/fuzz/fuzz_targets/`) and by `tests/fuzz_corpus.rs`, which
//! replays the committed corpus (`tests/fuzz/corpus/TARGET/`) on every `cargo test`.

use coldforge::augment::Recipe;
use coldforge::cold::{FrameName, SequenceId};
use coldforge::manifest::{self, Table};
use coldforge::omni::{Calibration, Filter, UnwrapMap};
use coldforge::plan::Plan;
use coldforge::shard::{self, Codec, Container, SampleMeta};
use std::path::Path;

/// Where fuzz input claims to come from, in error messages.
const ORIGIN: &str = "fuzz-input";

/// A fuzz target's body.
pub type Target = fn(&[u8]);

/// The targets, by name, as `cargo fuzz` knows them.
pub const TARGETS: [(&str, Target); 11] = [
    ("cold_name", cold_name),
    ("places_lst", places_lst),
    ("recipe", recipe),
    ("plan", plan),
    ("calibration", calibration),
    ("manifest", manifest_csv),
    ("set_definition", set_definition),
    ("index_json", index_json),
    ("key_table", key_table),
    ("shard", shard_bytes),
    ("image", image_input),
];

/// A small test image, the same every time: effects and unwrapping run on it.
fn test_image(w: u32, h: u32) -> image::RgbImage {
    image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x * 7 + y) as u8, (y * 13) as u8, (x ^ y) as u8])
    })
}

/// COLD frame file names and the sequence names found in folder names.
pub fn cold_name(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match FrameName::parse(text) {
        Ok(name) => {
            // The canonical name parses back to the same frame (COLD writes 6 decimals, as we do).
            let again = FrameName::parse(&name.file_name())
                .unwrap_or_else(|e| panic!("canonical name of {text:?} does not parse: {e}"));
            assert_eq!(again.time_us, name.time_us, "{text:?}");
            assert_eq!(again.file_name(), name.file_name(), "{text:?}");
        }
        Err(e) => drop(e.to_string()),
    }
    if let Some(id) = SequenceId::find_in(text) {
        let shown = id.to_string();
        assert_eq!(SequenceId::find_in(&shown), Some(id), "{text:?} → {shown}");
    }
}

/// `localization/places.lst`.
pub fn places_lst(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let places = coldforge::ingest::places::parse(text);
    let lines = text.lines().count().max(1);
    for (file, (_, line)) in &places.labels {
        assert!(
            *line >= 1 && *line <= lines,
            "{file} on line {line} of {lines}"
        );
        assert!(!places.conflicting.contains_key(file));
    }
    for p in &places.problems {
        assert!(p.line >= 1 && p.line <= lines, "problem on line {}", p.line);
    }
}

/// Recipe text and its JSON form.
pub fn recipe(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match Recipe::parse(text) {
        Ok(r) => {
            let shown = r.to_string();
            let back = Recipe::parse(&shown)
                .unwrap_or_else(|e| panic!("{text:?} shown as {shown:?} does not parse: {e}"));
            assert_eq!(back, r, "text form of {text:?}");
            let json = r.to_json();
            let back = Recipe::from_json(&json)
                .unwrap_or_else(|e| panic!("{text:?} as JSON {json} does not parse: {e}"));
            assert_eq!(back, r, "JSON form of {text:?}");
            let img = test_image(24, 8);
            let out = r.apply(&img);
            assert_eq!(out.dimensions(), img.dimensions());
        }
        Err(e) => drop(e.to_string()),
    }
    if let Ok(r) = Recipe::from_json(text) {
        let shown = r.to_string();
        assert_eq!(
            Recipe::parse(&shown).ok(),
            Some(r),
            "JSON {text:?} shown as {shown:?}"
        );
    }
}

/// Plan files: parsed, checked, and a few of their recipes drawn (for a 512 × 128 panorama, as the
/// check draws them) and applied to a small image.
pub fn plan(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match Plan::parse(text, Path::new(ORIGIN)) {
        Ok(plan) => {
            let n = plan.variants();
            assert!(n > 0, "a checked plan gives variants");
            let img = test_image(32, 8);
            for v in [0, n / 2, n - 1] {
                let r = plan
                    .recipe(7, "fr-a-seq1-cloudy1-00001", v, 512, 128)
                    .unwrap_or_else(|e| panic!("variant {v} of a checked plan: {e}"));
                assert_eq!(r.apply(&img).dimensions(), (32, 8));
            }
            assert!(
                plan.recipe(7, "k", n, 512, 128).is_err(),
                "variant {n} of {n}"
            );
        }
        Err(e) => drop(e.to_string()),
    }
}

/// Calibration files (and synth.json's camera): validated, then unwrapped at a small size.
pub fn calibration(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let calib = match Calibration::parse(text, Path::new(ORIGIN)) {
        Ok(c) => c,
        Err(e) => return drop(e.to_string()),
    };
    let (w, h) = (48, 40);
    if let Err(e) = calib.validate(w, h) {
        return drop(e.to_string());
    }
    let small = calib.resized(calib.height.min(8), calib.width.min(32));
    for filter in [Filter::Bilinear, Filter::Area] {
        match UnwrapMap::new(&small, w, h, filter) {
            Ok(map) => {
                let mut pano = coldforge::omni::unwrap(&test_image(w, h), &map);
                assert_eq!(pano.dimensions(), map.dimensions());
                coldforge::omni::unwrap::apply_masks(&mut pano, &small);
            }
            Err(e) => drop(e.to_string()),
        }
    }
}

/// Frames and set manifests (CSV), and the pools the pair sampler builds from them.
pub fn manifest_csv(data: &[u8]) {
    let path = Path::new(ORIGIN);
    match Table::from_reader(path, data, &manifest::FRAME_COLUMNS) {
        Ok(table) => match manifest::frames_of(&table) {
            Ok(frames) => {
                for f in &frames {
                    assert!(manifest::is_valid_key(&f.key));
                    assert!(f.x.is_finite() && f.y.is_finite() && f.yaw.is_finite());
                }
            }
            Err(e) => drop(e.to_string()),
        },
        Err(e) => drop(e.to_string()),
    }
    if let Ok(table) = Table::from_reader(path, data, &["key", "room", "x", "y"])
        && let Err(e) = coldforge::pairs::Pool::from_table(&table, path)
    {
        drop(e.to_string());
    }
}

/// Set definition files, built over a small fixed manifest.
pub fn set_definition(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let def = match coldforge::sets::Definition::parse(text, Path::new(ORIGIN)) {
        Ok(d) => d,
        Err(e) => return drop(e.to_string()),
    };
    let frames = fixed_frames();
    match def.build(&frames) {
        Ok(sets) => assert_eq!(sets.len(), def.sets.len()),
        Err(e) => drop(e.to_string()),
    }
}

/// Twelve frames of two sequences and three rooms.
fn fixed_frames() -> Vec<manifest::FrameRecord> {
    let mut csv = manifest::FRAME_COLUMNS.join(",");
    for k in 0..12 {
        let (seq, cond) = if k < 6 {
            ("seq1_cloudy1", "cloudy")
        } else {
            ("seq2_night1", "night")
        };
        csv.push_str(&format!(
            "\nfr-a-{k:05},cold-freiburg,part_a,{seq},{cond},1,f{k}.jpeg,{}.000000,{k}.5,0.25,0.1,{},640,480",
            1000 + k,
            ["CR-A", "KT-A", "1PO-A"][k % 3]
        ));
    }
    let table = Table::from_reader(Path::new("fixed"), csv.as_bytes(), &manifest::FRAME_COLUMNS)
        .expect("the fixed manifest reads");
    manifest::frames_of(&table).expect("the fixed manifest is valid")
}

/// `index.json` of a shard folder.
pub fn index_json(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match coldforge::dataset::parse_index(text, Path::new(ORIGIN)) {
        Ok(index) => {
            // What `verify`, `pairs` and the trainer rely on once the index is read.
            assert_eq!(index.total, index.config.total());
            assert_eq!(index.shards.len(), index.config.shards());
            let sum: usize = index.shards.iter().map(|s| s.samples).sum();
            assert_eq!(sum, index.total);
        }
        Err(e) => drop(e.to_string()),
    }
}

/// A shard folder's key table (`index.keys`), opened from a folder of its own with no shards: every
/// lookup, a full scan and reading a sample must answer or fail cleanly.
pub fn key_table(data: &[u8]) {
    use coldforge::dataset::KeyTable;
    let dir = std::env::temp_dir().join(format!("coldforge-fuzz-key-table-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    std::fs::write(dir.join(coldforge::dataset::KEYS_FILE), data).expect("the table is written");
    match KeyTable::open(&dir) {
        Ok(table) => {
            let mut n = 0u64;
            let scan = table.for_each(|_| n += 1);
            if scan.is_ok() {
                assert_eq!(n, table.len());
            }
            for key in ["a-v000", "seq-v011", ""] {
                if let Ok(found) = table.candidates(key) {
                    assert!(found.len() as u64 <= table.len());
                }
                // No shard is there: reading must fail with an error, not panic.
                assert!(table.read(key).is_err());
            }
        }
        Err(e) => drop(e.to_string()),
    }
}

/// A shard's bytes: the first four bytes choose a span (as an index entry would), the rest is the file.
/// The span is read as `get` reads it; the whole file is also split as one frame, each in both
/// containers, and every sample read has its image decoded and its metadata parsed, as `verify` does.
pub fn shard_bytes(data: &[u8]) {
    let Some((head, file)) = data.split_first_chunk::<4>() else {
        return;
    };
    let offset = u64::from(u16::from_le_bytes([head[0], head[1]]));
    let length = u64::from(u16::from_le_bytes([head[2], head[3]]));
    let mut samples = Vec::new();
    for container in [Container::TarZst, Container::Tar] {
        samples.push(shard::read_sample_from(
            std::io::Cursor::new(file),
            container,
            offset,
            length,
        ));
        samples.push(shard::split_frame(file, container));
    }
    for sample in samples {
        let shard::SampleBytes {
            image_name: name,
            image: img,
            json,
            ..
        } = match sample {
            Ok(s) => s,
            Err(e) => {
                drop(e);
                continue;
            }
        };
        let codec = match name.rsplit_once('.').map(|(_, ext)| ext) {
            Some("jpg") => Codec::Jpg,
            Some("png") => Codec::Png,
            _ => Codec::Npy,
        };
        if let Ok(decoded) = codec.decode(&img) {
            assert!(decoded.width() > 0 && decoded.height() > 0 || decoded.as_raw().is_empty());
        }
        let _ = serde_json::from_slice::<SampleMeta>(&json);
    }
}

/// JPEG and PNG input to `unwrap` and `apply`: decoded as the commands decode files, unwrapped with a
/// calibration fitted to the image, and run through a recipe of every effect.
pub fn image_input(data: &[u8]) {
    let img = match image::load_from_memory(data) {
        Ok(i) => i.to_rgb8(),
        Err(e) => return drop(e.to_string()),
    };
    let (w, h) = img.dimensions();
    if w < 2 || h < 2 || u64::from(w) * u64::from(h) > 1 << 20 {
        return;
    }
    let r = f64::from(w.min(h)) / 2.0;
    let calib = Calibration {
        cx: f64::from(w) / 2.0,
        cy: f64::from(h) / 2.0,
        r_inner: r * 0.25,
        r_outer: r * 0.95,
        height: 8,
        width: 32,
        theta0_deg: 90.0,
        masks: Vec::new(),
        confidence: None,
    };
    if let Ok(map) = UnwrapMap::new(&calib, w, h, Filter::Area) {
        assert_eq!(coldforge::omni::unwrap(&img, &map).dimensions(), (32, 8));
    }
    let every = Recipe::parse(
        "brightness(-40); contrast(1.3); equalize; sharpen; blur; saturation(0.7); rotate(90); \
         light(shape=trapezoid, cx=3, cy=2, size=5, peak=120, sign=+1, flipped=true)",
    )
    .expect("the recipe of every effect parses");
    if u64::from(w) * u64::from(h) <= 1 << 16 {
        assert_eq!(every.apply(&img).dimensions(), (w, h));
    }
}
