//! The cells of each table: what each trains on and how, as `coldforge train` arguments, and the budget
//! that sizes them.

use super::Layout;
use crate::pairs::Task;
use crate::train::arch::Arch;
use crate::train::config::Objective;
use crate::train::setup::TrainOptions;
use crate::train::spec::{LEGACY_POOL, ModelSpec};
use crate::{Error, Result};
use serde::Serialize;
use std::path::PathBuf;

/// A table of the paper (and two of ours: the margin and the pooling it leaves open).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PaperTable {
    /// The paper's comparison: Siamese on training set 1, Siamese + augmentation (training set 2), HOG,
    /// gist; and the same network on cloudy images without augmentation.
    Comparison,
    /// Same-room share of the training pairs (localization, training set 1).
    Ratios,
    /// Augmentation (training set 2): 1 epoch 50/50, half the epochs and all of them at 40/60.
    Augmentation,
    /// Room discrimination per architecture.
    Architectures,
    /// Room discrimination, batch 16 against the paper's 256.
    Batch,
    /// Room discrimination per head.
    Heads,
    /// Ours: the contrastive margin α = 1 against α = 2 (localization, training set 1).
    Margin,
    /// Ours: flattening the last convolutional layer against an adaptive 4 × 16 pool.
    Pool,
}

impl PaperTable {
    /// Every table, in the order `all` runs them.
    pub const ALL: [PaperTable; 8] = [
        PaperTable::Comparison,
        PaperTable::Ratios,
        PaperTable::Augmentation,
        PaperTable::Architectures,
        PaperTable::Batch,
        PaperTable::Heads,
        PaperTable::Margin,
        PaperTable::Pool,
    ];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PaperTable::Comparison => "comparison",
            PaperTable::Ratios => "ratios",
            PaperTable::Augmentation => "augmentation",
            PaperTable::Architectures => "architectures",
            PaperTable::Batch => "batch",
            PaperTable::Heads => "heads",
            PaperTable::Margin => "margin",
            PaperTable::Pool => "pool",
        }
    }

    /// Whether its figures are localization errors (else room discrimination).
    pub fn localizes(self) -> bool {
        matches!(
            self,
            PaperTable::Comparison
                | PaperTable::Ratios
                | PaperTable::Augmentation
                | PaperTable::Margin
                | PaperTable::Pool
        )
    }
}

/// What a cell trains on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Training {
    /// Training set 1: cloudy, night and sunny images (panoramas/training1).
    Set1,
    /// Training set 2: cloudy images × the plan's augmentations (the shards).
    Set2,
    /// The cloudy images of training set 2 without augmentation (panoramas/training2_source).
    CloudyOnly,
}

impl Training {
    fn data(self, l: &Layout) -> PathBuf {
        match self {
            Training::Set1 => l.at("panoramas/training1/panoramas.csv"),
            Training::Set2 => l.at("shards"),
            Training::CloudyOnly => l.at("panoramas/training2_source/panoramas.csv"),
        }
    }

    /// What it is, in words (a chart's legend, a table's row).
    pub fn label(self) -> &'static str {
        match self {
            Training::Set1 => "training set 1",
            Training::Set2 => "training set 2",
            Training::CloudyOnly => "cloudy images, no augmentation",
        }
    }
}

/// Where a Siamese cell's weights start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Init {
    /// Drawn at random (the paper's networks without ImageNet weights).
    Scratch,
    /// A room classifier of the same network trained first on the same training set (`coldforge train
    /// --objective classify`): its extractor and head but the last layer start the Siamese run (`--init`).
    /// Our stand-in for the paper's ImageNet pretraining, which cannot be downloaded here; it sees only
    /// the cell's own training images and their room labels.
    Rooms,
    /// The same with a place classifier (`--place-cell`'s squares of each room): it keeps where in a room
    /// an image was taken, which a room classifier is trained to ignore.
    Places,
}

impl Init {
    /// Parses `scratch`, `rooms` or `places`.
    ///
    /// # Errors
    /// Another word.
    pub fn parse(text: &str) -> Result<Init> {
        match text {
            "scratch" => Ok(Init::Scratch),
            "rooms" => Ok(Init::Rooms),
            "places" => Ok(Init::Places),
            _ => Err(Error::invalid(format!(
                "⟨init⟩ {text}: give places, rooms or scratch"
            ))),
        }
    }

    /// Whether each Siamese cell starts from a classifier trained first.
    pub fn from_classifier(self) -> bool {
        self != Init::Scratch
    }

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Init::Scratch => "scratch",
            Init::Rooms => "rooms",
            Init::Places => "places",
        }
    }
}

/// How every cell trains; each cell changes one or two of these.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Protocol {
    /// Architecture of the localization cells.
    pub arch: Arch,
    /// Input height and width.
    pub input: [usize; 2],
    /// Epochs.
    pub epochs: usize,
    /// Pairs per epoch (None: one per image of training set 1).
    pub pairs_per_epoch: Option<usize>,
    /// Learning rate.
    pub lr: f64,
    /// Pairs per step.
    pub batch: usize,
    /// Share of same-room pairs of the localization cells (the paper's best: 0.4).
    pub same: f64,
    /// Contrastive margin.
    pub margin: f64,
    /// The adaptive pool before the head (None: none).
    pub pool: Option<[usize; 2]>,
    /// Head of the localization cells.
    pub head: Vec<usize>,
    /// Where the Siamese cells' weights start.
    pub init: Init,
    /// Epochs of the classifiers (the comparison's CNN rows, and each Siamese cell's start unless
    /// [`Init::Scratch`]); the budget does not change them.
    pub classifier_epochs: usize,
    /// The side (m) of the squares of the comparison's place-classifier row (`--place-cell`; None: no
    /// such row).
    pub place_cell: Option<f64>,
    /// Seed.
    pub seed: u64,
}

impl Protocol {
    /// Refuses settings that contradict each other.
    ///
    /// # Errors
    /// `--init places` without `--place-cell`.
    pub fn check(&self) -> Result<()> {
        if self.init == Init::Places && self.place_cell.is_none() {
            return Err(Error::invalid(
                "⟨init⟩ places starts each Siamese network from a place classifier, but ⟨place_cell⟩ is none: give the squares' side with ⟨place_cell⟩ M, or ⟨init⟩ rooms or scratch",
            ));
        }
        Ok(())
    }
}

// The command line's texts of a size, a pool and a head (the model's, used by `train` too).
pub use crate::train::spec::{head_text, pool_text, size_text};

/// One cell: a run folder, the table rows it fills, and what it trains.
#[derive(Debug, Clone)]
pub struct Cell {
    /// Its run folder's name (`runs/NAME`; also its method name in localize.json).
    pub name: String,
    /// The tables (and row labels) it fills.
    pub rows: Vec<(PaperTable, String)>,
    /// What it trains on.
    pub training: Training,
    /// A sentence for the stage log.
    pub what: String,
    /// What `train` is given (its run folder aside), made from the fields below.
    pub train: TrainOptions,
    /// Whether it is localized.
    pub localize: bool,
    /// The network.
    pub spec: ModelSpec,
    /// Pairs per step.
    pub batch: usize,
    /// Epochs it trains.
    pub epochs: usize,
    /// Pairs per epoch (images per epoch for a classifier).
    pub pairs_per_epoch: usize,
    /// Whether it is a room classifier (`--objective classify`), described by its penultimate layer.
    pub classifier: bool,
}

/// What a cell changes in the recipe.
#[derive(Debug, Clone, Default)]
pub struct Change {
    classify: bool,
    /// A classifier of places (squares of [`Protocol::place_cell`]), not rooms.
    place: bool,
    arch: Option<Arch>,
    task_room: bool,
    same: Option<f64>,
    epochs: Option<usize>,
    batch: Option<usize>,
    margin: Option<f64>,
    pool: Option<Option<[usize; 2]>>,
    head: Option<Vec<usize>>,
}

/// How many pairs an epoch has by default: one per image of training set 1 (the paper's), for every
/// training set, so the comparison trains every network on as many pairs (training set 2: at most one per
/// sample; the cloudy-only set's fewer images are drawn again).
#[derive(Debug, Clone, Copy)]
pub struct EpochPairs {
    /// Images of training set 1.
    pub set1_images: usize,
    /// Samples of training set 2.
    pub set2_samples: usize,
}

impl EpochPairs {
    /// The default pairs per epoch of `training`.
    fn of(self, training: Training) -> usize {
        match training {
            Training::Set2 => self.set1_images.min(self.set2_samples),
            Training::Set1 | Training::CloudyOnly => self.set1_images,
        }
    }
}

/// Every cell of `tables` whose network fits the input, cells with the same arguments merged (a row of
/// several tables is trained once).
pub fn all(tables: &[PaperTable], r: &Protocol, l: &Layout, epoch: EpochPairs) -> Vec<Cell> {
    let mut cells: Vec<Cell> = Vec::new();
    let mut add = |cell: Cell| match cells.iter_mut().find(|c| c.train == cell.train) {
        Some(same) => {
            same.rows.extend(cell.rows);
            same.localize |= cell.localize;
        }
        None => cells.push(cell),
    };
    for &t in tables {
        for (label, training, change) in rows(t, r) {
            let cell = make(t, &label, training, &change, r, l, epoch);
            if cell.spec.validate().is_err() {
                continue; // the report lists the row as not run: the input is too small for it
            }
            if !cell.classifier && r.init.from_classifier() {
                // The classifier it starts from trains first (a cell of no row unless one names it).
                let mut start = classifier(training, &change, r, l, epoch);
                start.rows.clear();
                start.localize = false;
                add(start);
            }
            add(cell);
        }
    }
    cells
}

/// The classifier of `training` that a Siamese cell with change `c` starts from (a place classifier
/// with [`Init::Places`], else a room classifier: then also the comparison's CNN row): the same
/// extractor, input and pool, the head but its last layer.
fn classifier(training: Training, c: &Change, r: &Protocol, l: &Layout, epoch: EpochPairs) -> Cell {
    let place = r.init == Init::Places;
    let change = Change {
        classify: true,
        place,
        arch: c.arch,
        pool: c.pool,
        head: c.head.clone(),
        batch: c.batch,
        ..Change::default()
    };
    let row = if place { PLACE_ROW } else { CNN_ROW };
    make(PaperTable::Comparison, row, training, &change, r, l, epoch)
}

/// The comparison's row of a room classifier's descriptor (the paper's AlexNet of Cebollada et al. 2022).
pub const CNN_ROW: &str = "CNN (room classifier)";

/// The comparison's row of a place classifier's descriptor (ours: rooms cut into squares, so the network
/// has to keep where in a room an image was taken).
pub const PLACE_ROW: &str = "CNN (place classifier)";

/// The paper's rows of table `t`, as changes to the recipe.
pub fn rows(t: PaperTable, r: &Protocol) -> Vec<(String, Training, Change)> {
    let pct = |s: f64| format!("{:.0}/{:.0}", 100.0 * s, 100.0 * (1.0 - s));
    match t {
        PaperTable::Comparison => {
            let mut rows = vec![
                ("Siamese".into(), Training::Set1, Change::default()),
                (
                    "Siamese + augmentation".into(),
                    Training::Set2,
                    Change::default(),
                ),
                (
                    "Siamese, cloudy only (no augmentation)".into(),
                    Training::CloudyOnly,
                    Change::default(),
                ),
                (
                    CNN_ROW.into(),
                    Training::Set1,
                    Change {
                        classify: true,
                        ..Change::default()
                    },
                ),
            ];
            if r.place_cell.is_some() {
                rows.push((
                    PLACE_ROW.into(),
                    Training::Set1,
                    Change {
                        classify: true,
                        place: true,
                        ..Change::default()
                    },
                ));
            }
            rows
        }
        PaperTable::Ratios => [0.8, 0.5, 0.4, 0.3, 0.2]
            .into_iter()
            .map(|s| {
                (
                    pct(s),
                    Training::Set1,
                    Change {
                        same: Some(s),
                        ..Change::default()
                    },
                )
            })
            .collect(),
        PaperTable::Augmentation => vec![
            (
                "1 epoch, 50/50".into(),
                Training::Set2,
                Change {
                    epochs: Some(1),
                    same: Some(0.5),
                    ..Change::default()
                },
            ),
            (
                format!("{} epochs, {}", r.epochs.div_ceil(2), pct(r.same)),
                Training::Set2,
                Change {
                    epochs: Some(r.epochs.div_ceil(2)),
                    ..Change::default()
                },
            ),
            (
                format!("{} epochs, {}", r.epochs, pct(r.same)),
                Training::Set2,
                Change::default(),
            ),
        ],
        PaperTable::Architectures => Arch::ALL
            .into_iter()
            .map(|a| {
                (
                    a.name().to_string(),
                    Training::Set1,
                    Change {
                        arch: Some(a),
                        task_room: true,
                        same: Some(0.5),
                        ..Change::default()
                    },
                )
            })
            .collect(),
        PaperTable::Batch => [16, 256]
            .into_iter()
            .map(|b| {
                (
                    format!("batch {b}, 5/95"),
                    Training::Set1,
                    Change {
                        task_room: true,
                        same: Some(0.05),
                        batch: Some(b),
                        ..Change::default()
                    },
                )
            })
            .collect(),
        PaperTable::Heads => [vec![500, 500, 5], vec![500, 100, 10], vec![1000, 1000, 10]]
            .into_iter()
            .map(|h| {
                (
                    head_text(&h),
                    Training::Set1,
                    Change {
                        task_room: true,
                        same: Some(0.1),
                        head: Some(h),
                        ..Change::default()
                    },
                )
            })
            .collect(),
        PaperTable::Margin => [1.0, 2.0]
            .into_iter()
            .map(|m| {
                (
                    format!("α = {m}"),
                    Training::Set1,
                    Change {
                        margin: Some(m),
                        ..Change::default()
                    },
                )
            })
            .collect(),
        PaperTable::Pool => [None, Some(LEGACY_POOL)]
            .into_iter()
            .map(|pool| {
                (
                    format!("pool {}", pool_text(pool)),
                    Training::Set1,
                    Change {
                        pool: Some(pool),
                        ..Change::default()
                    },
                )
            })
            .collect(),
    }
}

fn make(
    t: PaperTable,
    label: &str,
    training: Training,
    c: &Change,
    r: &Protocol,
    l: &Layout,
    epoch: EpochPairs,
) -> Cell {
    let spec = ModelSpec {
        arch: c.arch.unwrap_or(r.arch),
        head: c.head.clone().unwrap_or_else(|| r.head.clone()),
        input: r.input,
        pool: c.pool.unwrap_or(r.pool),
    };
    let batch = c.batch.unwrap_or(r.batch);
    let pairs = r.pairs_per_epoch.unwrap_or(epoch.of(training)).max(1);
    let (arch, pool) = (spec.arch.name(), pool_text(spec.pool));
    let t_name = match training {
        Training::Set1 => "t1",
        Training::Set2 => "t2",
        Training::CloudyOnly => "cloudy",
    };
    let base = TrainOptions {
        arch: arch.to_string(),
        input: spec.input,
        pairs_per_epoch: Some(pairs),
        batch,
        lr: r.lr,
        pool: spec.pool,
        seed: r.seed,
        ..TrainOptions::new(training.data(l))
    };
    if c.classify {
        // The head but its last layer; `train` adds one output per room.
        let head = head_text(&spec.head[..spec.head.len() - 1]);
        let epochs = r.classifier_epochs;
        let place = if c.place { r.place_cell } else { None };
        let train = TrainOptions {
            objective: Objective::Classify,
            epochs: Some(epochs),
            head: Some(head.clone()),
            // Centred inputs: from [0, 1] inputs the classifier does not leave the majority room at
            // lr 0.01.
            imagenet: Some(true),
            place_cell: place,
            ..base
        };
        let (kind, classes) = match place {
            Some(m) => (format!("places{}m", slug(&m.to_string())), "places"),
            None => ("classify".to_string(), "rooms"),
        };
        return Cell {
            name: format!(
                "{arch}-{t_name}-{kind}-e{epochs}-b{batch}-p{}-h{}",
                slug(&pool),
                slug(&head)
            ),
            rows: vec![(t, label.to_string())],
            training,
            what: format!(
                "{arch} {} classifier on {} ({epochs} epochs × {pairs} images, batch {batch}, pool {pool}, head {head}-{classes})",
                if place.is_some() { "place" } else { "room" },
                training.label()
            ),
            train,
            localize: t.localizes(),
            spec,
            batch,
            epochs,
            pairs_per_epoch: pairs,
            classifier: true,
        };
    }
    let same = c.same.unwrap_or(r.same);
    let epochs = c.epochs.unwrap_or(r.epochs);
    let margin = c.margin.unwrap_or(r.margin);
    let task = if c.task_room { "room" } else { "pose" };
    let head = head_text(&spec.head);
    let mut train = TrainOptions {
        task: if c.task_room { Task::Room } else { Task::Pose },
        same,
        epochs: Some(epochs),
        margin,
        head: Some(head.clone()),
        ..base
    };
    let mut name = format!(
        "{arch}-{t_name}-{task}-s{}-e{epochs}-b{batch}-m{}-p{}-h{}",
        (same * 100.0).round(),
        slug(&margin.to_string()),
        slug(&pool),
        slug(&head),
    );
    let mut start = String::new();
    if r.init.from_classifier() {
        let from = classifier(training, c, r, l, epoch);
        train.init = Some(super::run_dir(l, &from.name));
        let (suffix, kind) = match r.place_cell.filter(|_| r.init == Init::Places) {
            Some(m) => (format!("-initplaces{}m", slug(&m.to_string())), "place"),
            None => ("-init".to_string(), "room"),
        };
        name.push_str(&suffix);
        start = format!(", from the {kind} classifier {}", from.name);
    }
    Cell {
        name,
        rows: vec![(t, label.to_string())],
        training,
        what: format!(
            "{arch} on {} ({task} task, {:.0} % same-room pairs, {epochs} epochs × {pairs} pairs, batch {batch}, α {margin}, pool {pool}, head {head}{start})",
            training.label(),
            100.0 * same
        ),
        train,
        localize: t.localizes(),
        spec,
        batch,
        epochs,
        pairs_per_epoch: pairs,
        classifier: false,
    }
}

/// A name part: lower-case letters and digits, anything else `-`.
fn slug(s: &str) -> String {
    s.chars()
        .map(|ch| {
            if ch.is_ascii_alphanumeric() {
                ch.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recipe() -> Protocol {
        Protocol {
            arch: Arch::Simple1,
            input: [32, 128],
            epochs: 4,
            pairs_per_epoch: None,
            lr: 0.01,
            batch: 16,
            same: 0.4,
            margin: 1.0,
            pool: Some(LEGACY_POOL),
            head: vec![500, 500, 5],
            init: Init::Scratch,
            classifier_epochs: 3,
            place_cell: None,
            seed: 1,
        }
    }

    fn layout() -> Layout {
        Layout {
            out: "e".into(),
            building: "b".into(),
            seed: 1,
        }
    }

    const EPOCH: EpochPairs = EpochPairs {
        set1_images: 800,
        set2_samples: 300,
    };

    #[test]
    fn rows_with_the_same_arguments_share_one_cell() {
        let tables = [
            PaperTable::Comparison,
            PaperTable::Ratios,
            PaperTable::Margin,
            PaperTable::Pool,
        ];
        let cells = all(&tables, &recipe(), &layout(), EPOCH);
        // Comparison 3 + its CNN + ratios 4 others + α = 2 + pool none: the 40/60, α = 1 and 4 × 16 rows
        // are the comparison's Siamese cell.
        assert_eq!(
            cells.len(),
            3 + 1 + 4 + 1 + 1,
            "{:?}",
            cells.iter().map(|c| &c.name).collect::<Vec<_>>()
        );
        let siamese = &cells[0];
        let labels: Vec<&str> = siamese.rows.iter().map(|(_, l)| l.as_str()).collect();
        assert_eq!(labels, ["Siamese", "40/60", "α = 1", "pool 4x16"]);
        assert_eq!(siamese.train.pool, Some([4, 16]));
        // An epoch is one pair per image of training set 1, at most one per sample of training set 2.
        assert_eq!(siamese.pairs_per_epoch, 800);
        assert_eq!(cells[1].training, Training::Set2);
        assert_eq!(cells[1].pairs_per_epoch, 300);
        let names: std::collections::BTreeSet<&str> =
            cells.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names.len(), cells.len(), "names are unique");
    }

    #[test]
    fn a_classifier_start_trains_first_on_the_same_set_and_is_the_cnn_row() {
        let r = Protocol {
            init: Init::Rooms,
            pool: None,
            ..recipe()
        };
        let cells = all(&[PaperTable::Comparison], &r, &layout(), EPOCH);
        let names: Vec<&str> = cells.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(cells.len(), 6, "{names:?}");
        for pair in cells.chunks(2) {
            let (start, siamese) = (&pair[0], &pair[1]);
            assert!(start.classifier && !siamese.classifier, "{names:?}");
            assert_eq!(start.training, siamese.training, "the same training set");
            assert_starts_from(siamese, start);
            assert!(siamese.name.ends_with("-init"));
            assert_eq!(start.train.objective, Objective::Classify);
            assert_eq!(start.train.head.as_deref(), Some("500-500"));
            assert_eq!(start.train.epochs, Some(3));
            assert_eq!(start.train.imagenet, Some(true));
        }
        // Training set 1's classifier is the CNN row too, localized; the others only start a network.
        assert_eq!(
            cells[0].rows,
            [(PaperTable::Comparison, CNN_ROW.to_string())]
        );
        assert!(cells[0].localize);
        assert!(cells[2].rows.is_empty() && !cells[2].localize);
        assert_eq!(cells[2].training, Training::Set2);
        assert_eq!(cells[4].training, Training::CloudyOnly);
        // From scratch, the CNN row is still trained, and no Siamese cell names --init.
        let scratch = all(&[PaperTable::Comparison], &recipe(), &layout(), EPOCH);
        assert_eq!(scratch.len(), 4);
        assert!(scratch.iter().all(|c| c.train.init.is_none()));
        assert_eq!(scratch.iter().filter(|c| c.classifier).count(), 1);
    }

    /// `siamese` names `start`'s run folder as its `--init`.
    fn assert_starts_from(siamese: &Cell, start: &Cell) {
        assert_eq!(
            siamese.train.init,
            Some(super::super::run_dir(&layout(), &start.name))
        );
    }

    #[test]
    fn a_places_start_is_each_training_sets_place_classifier_and_training_set_1s_is_the_place_row()
    {
        let r = Protocol {
            init: Init::Places,
            place_cell: Some(2.5),
            pool: None,
            ..recipe()
        };
        let cells = all(&[PaperTable::Comparison], &r, &layout(), EPOCH);
        let names: Vec<&str> = cells.iter().map(|c| c.name.as_str()).collect();
        // Per training set a place classifier then its Siamese network; then the room classifier (CNN row).
        assert_eq!(cells.len(), 7, "{names:?}");
        for pair in cells[..6].chunks(2) {
            let (start, siamese) = (&pair[0], &pair[1]);
            assert!(start.classifier && !siamese.classifier, "{names:?}");
            assert_eq!(start.training, siamese.training);
            assert!(start.train.place_cell == Some(2.5), "{names:?}");
            assert_starts_from(siamese, start);
            assert!(
                siamese.name.ends_with("-initplaces2-5m"),
                "{}",
                siamese.name
            );
        }
        // Training set 1's start is the place row (trained once); the CNN row is its room classifier.
        assert_eq!(
            cells[0].rows,
            [(PaperTable::Comparison, PLACE_ROW.to_string())]
        );
        assert!(cells[0].localize && cells[2].rows.is_empty() && !cells[2].localize);
        let cnn = &cells[6];
        assert!(cnn.classifier && cnn.localize);
        assert_eq!(cnn.rows, [(PaperTable::Comparison, CNN_ROW.to_string())]);
        assert_eq!(cnn.train.place_cell, None);
        // Without squares there is no place classifier to start from.
        let refused = Protocol {
            place_cell: None,
            ..r
        }
        .check()
        .unwrap_err()
        .to_string();
        assert!(
            refused.contains("`init` places") && refused.contains("`place_cell`"),
            "{refused}"
        );
    }

    #[test]
    fn a_place_cell_adds_the_place_classifier_row_of_training_set_1() {
        let r = Protocol {
            init: Init::Rooms,
            place_cell: Some(2.5),
            ..recipe()
        };
        let cells = all(&[PaperTable::Comparison], &r, &layout(), EPOCH);
        assert_eq!(cells.len(), 7);
        let place = cells.last().unwrap();
        assert!(place.classifier && place.localize);
        assert_eq!(place.training, Training::Set1);
        assert_eq!(
            place.rows,
            [(PaperTable::Comparison, PLACE_ROW.to_string())]
        );
        assert!(place.name.contains("-places2-5m-"), "{}", place.name);
        assert!(place.train.place_cell == Some(2.5));
        // The Siamese cells still start from room classifiers, which name no place cell.
        let rooms = cells
            .iter()
            .filter(|c| c.classifier && c.name != place.name);
        assert_eq!(rooms.count(), 3);
        assert_eq!(
            cells
                .iter()
                .filter(|c| c.train.place_cell.is_some())
                .count(),
            1
        );
    }

    #[test]
    fn networks_the_input_is_too_small_for_are_left_out() {
        let cells = all(&[PaperTable::Architectures], &recipe(), &layout(), EPOCH);
        let archs: Vec<Arch> = cells.iter().map(|c| c.spec.arch).collect();
        // AlexNet's map vanishes below about 63 pixels high; every other extractor takes 32 × 128.
        assert!(!archs.contains(&Arch::Alexnet));
        assert_eq!(archs.len(), Arch::ALL.len() - 1);
        assert!(cells.iter().all(|c| !c.localize));
    }
}
