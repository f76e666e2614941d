//! The paper's own figures (Cabrera et al., COLD-Freiburg part A), quoted beside ours as a reference
//! column. They are COLD results; ours are the synthetic building's: compare the pattern, not the values.

use super::PaperTable;

/// The paper's mean localization error (m), cloudy / night / sunny, for row `index` (labelled `label`) of
/// a localization table.
pub fn localization(table: PaperTable, index: usize, label: &str) -> Option<[f64; 3]> {
    let rows: &[(&str, [f64; 3])] = match table {
        PaperTable::Comparison => &[
            ("Siamese", [0.1481, 0.4547, 0.6508]),
            ("Siamese + augmentation", [0.0325, 0.2573, 0.9913]),
            ("hog", [0.1634, 0.4509, 0.8198]),
            ("gist", [0.0519, 1.065, 0.8839]),
            // The paper's "AlexNet (Cebollada et al. 2022)": one CNN classifying rooms, its fc7 the descriptor.
            (super::cells::CNN_ROW, [0.0509, 0.2880, 0.3894]),
        ],
        // VGG16, training set 1, 500-500-5, batch 16, 30 epochs.
        PaperTable::Ratios => &[
            ("80/20", [0.1826, 0.5600, 0.8023]),
            ("50/50", [0.1747, 0.4837, 0.8383]),
            ("40/60", [0.1481, 0.4547, 0.6508]),
            ("30/70", [0.1518, 0.4908, 0.6630]),
            ("20/80", [0.1521, 0.4917, 0.6642]),
        ],
        // Training set 2: 1 epoch 50/50, 11 and 21 epochs 40/60 (ours: 1, half and all the epochs).
        PaperTable::Augmentation => {
            return [
                [0.0630, 0.4682, 1.1880],
                [0.0418, 0.3176, 1.0050],
                [0.0325, 0.2573, 0.9913],
            ]
            .get(index)
            .copied();
        }
        _ => &[],
    };
    rows.iter().find(|(l, _)| *l == label).map(|(_, v)| *v)
}

/// The paper's room discrimination (%): global (balanced), same room, different room, for a row label.
pub fn room(table: PaperTable, label: &str) -> Option<[f64; 3]> {
    let rows: &[(&str, [f64; 3])] = match table {
        // Batch 256, 5 epochs, 50/50, head 500-500-5.
        PaperTable::Architectures => &[
            ("simple1", [84.59, 98.16, 71.03]),
            ("simple2", [86.45, 98.87, 74.06]),
            ("alexnet", [86.10, 98.78, 73.41]),
            ("densenet", [86.06, 97.61, 74.52]),
            ("vgg11", [87.43, 99.08, 75.78]),
            ("vgg11_bn", [87.51, 97.49, 77.53]),
            ("vgg13", [89.65, 99.44, 79.86]),
            ("vgg13_bn", [88.52, 98.26, 78.77]),
            ("vgg16", [89.19, 99.47, 78.91]),
            ("vgg16_bn", [82.04, 92.68, 73.39]),
            ("vgg19", [89.17, 99.30, 79.04]),
            ("vgg19_bn", [86.58, 95.52, 77.64]),
        ],
        // VGG16, 5/95: batch 256 (9 epochs) and batch 16 (7 epochs).
        PaperTable::Batch => &[
            ("batch 256, 5/95", [94.94, 96.48, 93.39]),
            ("batch 16, 5/95", [95.50, 98.26, 92.74]),
        ],
        // VGG16, batch 16, 10/90, 7 epochs.
        PaperTable::Heads => &[("1000-1000-10", [96.16, 98.90, 93.41])],
        _ => &[],
    };
    rows.iter().find(|(l, _)| *l == label).map(|(_, v)| *v)
}
