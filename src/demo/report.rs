//! The demo's `report.html`: one self-contained page (images linked relative to it) that reads top to
//! bottom — the building and sets, the calibration, the effects, training set 2, training, room
//! discrimination, localization — and lists the commands that reproduce each stage.

use super::{Facts, shell_line};
use crate::localize::metrics::Summary;
use crate::localize::run::{LocalizeReport, file_part};
use crate::sets::Summary as SetsSummary;
use std::fmt::Write as _;
use std::path::Path;

pub use crate::report::escape_html as escape;

/// The images-per-set table: a header row, then a row per set (images, then per room).
pub fn set_rows(sets: &SetsSummary) -> Vec<Vec<String>> {
    let mut rooms: Vec<String> = sets
        .sets
        .iter()
        .flat_map(|s| s.rooms.keys().cloned())
        .collect();
    rooms.sort();
    rooms.dedup();
    let mut head = vec!["set".to_string(), "images".to_string()];
    head.extend(rooms.iter().cloned());
    let mut rows = vec![head.clone(), head.iter().map(|_| "---".into()).collect()];
    for s in &sets.sets {
        let mut row = vec![s.name.clone(), s.count.to_string()];
        row.extend(
            rooms
                .iter()
                .map(|r| s.rooms.get(r).copied().unwrap_or(0).to_string()),
        );
        rows.push(row);
    }
    rows
}

/// The paper's comparison-table layout: a row per method, its global mean error and one per condition
/// (the first method's conditions).
pub fn localization_rows(localize: &LocalizeReport) -> Vec<Vec<String>> {
    let conditions: Vec<&String> = localize
        .methods
        .first()
        .map(|m| m.conditions.keys().collect())
        .unwrap_or_default();
    let mut head = vec!["Descriptor".to_string(), "Global Error".to_string()];
    for c in &conditions {
        let mut t = c.to_string();
        if let Some(f) = t.get_mut(..1) {
            f.make_ascii_uppercase();
        }
        head.push(format!("{t} Error"));
    }
    let mut rows = vec![head.clone(), head.iter().map(|_| "---".into()).collect()];
    for m in &localize.methods {
        let mut row = vec![m.name.clone(), metres(m.overall.mean_error_m)];
        for c in &conditions {
            row.push(metres(
                m.conditions.get(*c).map_or(f64::NAN, |s| s.mean_error_m),
            ));
        }
        rows.push(row);
    }
    rows
}

fn metres(v: f64) -> String {
    format!("{v:.4} m")
}

fn percent(v: f64) -> String {
    format!("{:.2} %", 100.0 * v)
}

/// An HTML table from rows as `set_rows` gives them (header, separator, body).
fn table(rows: &[Vec<String>]) -> String {
    let mut h = String::from("<table>\n");
    for (i, row) in rows.iter().enumerate() {
        if i == 1 && row.iter().all(|c| c == "---") {
            continue;
        }
        let tag = if i == 0 { "th" } else { "td" };
        h.push_str("<tr>");
        for c in row {
            let _ = write!(h, "<{tag}>{}</{tag}>", escape(c));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
    h
}

fn figure(src: &str, caption: &str) -> String {
    format!(
        "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>\n",
        escape(src),
        escape(caption),
        escape(caption)
    )
}

const STYLE: &str = "body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.45;color:#222}\
table{border-collapse:collapse;margin:0.6em 0 1.2em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}\
th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}img{max-width:100%;border:1px solid #ddd}\
figure{margin:1em 0}figure.chart svg{max-width:100%;height:auto}figcaption{font-size:0.9em;color:#555}pre{background:#f6f6f6;padding:0.6em;overflow-x:auto;font-size:0.85em}\
.note{background:#fff7e0;border-left:4px solid #e0b000;padding:0.5em 0.8em}#page-check{color:#777;font-size:0.85em}";

/// Records script errors and, once the page has loaded, says whether every image shows — for a reader, and
/// for the headless-browser test.
const CHECK: &str = r#"<script>
const pageErrors = [];
window.addEventListener('error', e => pageErrors.push(e.message || ('cannot load ' + (e.target && e.target.getAttribute && e.target.getAttribute('src')))), true);
window.addEventListener('load', () => {
  const imgs = Array.from(document.images);
  const missing = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src'));
  document.getElementById('page-check').textContent = 'page check: ' + (imgs.length - missing.length) + ' of ' + imgs.length + ' images shown'
    + (missing.length ? '; missing: ' + missing.join(', ') : '')
    + (pageErrors.length ? '; errors: ' + pageErrors.join('; ') : '; no errors');
});
</script>"#;

/// Writes the report.
///
/// # Errors
/// A write failure.
pub fn write(f: &Facts, path: &Path) -> crate::Result<()> {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>coldforge demo report</title>\n<style>{STYLE}</style>\n{CHECK}\n</head><body>\n"
    );
    let _ = writeln!(
        h,
        "<h1>coldforge demo</h1>\n<p class=\"note\">Everything on this page comes from a <b>synthetic building</b> \
         (<code>coldforge synth</code>, scale {}, seed {}) in the COLD-Freiburg layout. These are synthetic results, \
         not COLD results, and not comparable digit for digit with the paper's tables.</p>\n\
         <p>The pipeline of Cabrera et al., <i>An experimental evaluation of Siamese Neural Networks for robot \
         localization using omnidirectional imaging in indoor environments</i>, end to end in {:.1} s. Every stage \
         ran as an ordinary coldforge command; the commands are listed at the end and in \
         <a href=\"commands.sh\">commands.sh</a>.</p>",
        f.scale, f.seed, f.total_s
    );

    h.push_str("<h2>1. The building and the sets</h2>\n");
    let _ = writeln!(
        h,
        "<p>Six sequences of path 2 (cloudy, night, sunny), ingested into manifests, split as the paper does: \
         training set 1 (three lighting conditions), the visual map (every 5th cloudy frame), test sets 1–3 \
         (one lighting condition each) and test set 4 (their union). K<sub>b</sub>, the largest distance between \
         two frames, is {:.2} m (the paper's: 18.99 m).</p>",
        f.sets.k_b
    );
    h.push_str(&table(&set_rows(&f.sets)));

    h.push_str("<h2>2. Calibration and unwrapping</h2>\n");
    let _ = writeln!(
        h,
        "<p>The mirror was estimated from 40 frames of seq2_cloudy3: centre within {:.2} px of the synthetic \
         truth, inner and outer radius within {:.2} and {:.2} px. Each set's frames were unwrapped into 128×512 \
         panoramas.</p>",
        f.calib_error[0], f.calib_error[1], f.calib_error[2]
    );

    h.push_str("<h2>3. Augmentation</h2>\n<p>Every effect of the paper on one map panorama (light shapes, brightness, sharpen and blur, contrast, equalization, saturation, rotation and combinations):</p>\n");
    h.push_str(&figure("effects-sheet.png", "The effects contact sheet"));
    let _ = writeln!(
        h,
        "<p>Training set 2: seq2_cloudy3 × the <code>small</code> plan (12 variants per panorama; the paper's \
         plan has 352), in shards verified against their index. Training set 1: {} cloudy, night and sunny \
         images.</p>",
        f.experiment
            .sets
            .iter()
            .find(|(n, _)| n == "training1")
            .map_or(0, |(_, c)| *c)
    );

    h.push_str("<h2>4. Training</h2>\n");
    let c = &f.config;
    let _ = writeln!(
        h,
        "<p>A Siamese network ({} extractor, head {}, input {}×{}, reduced from the paper's 128×512 to fit the \
         demo's time) trained with the contrastive loss on the <b>{}</b> task ({} % same-room pairs), {} pairs × {} \
         epochs, batch {}, SGD lr {} momentum {}, backend {}.</p>",
        escape(c.model.arch.name()),
        escape(
            &c.model
                .head
                .iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join("-")
        ),
        c.model.input[0],
        c.model.input[1],
        escape(c.task.as_str()),
        c.same * 100.0,
        c.pairs_per_epoch,
        c.epochs,
        c.batch,
        c.lr,
        c.momentum,
        escape(&c.backend)
    );
    let _ = writeln!(
        h,
        "<p>The comparison table trains the same network three times: on training set 1, on training set 2 \
         (the augmentations), and on the cloudy images of training set 2 without augmentation; with \
         <code>--init places</code> (the default) each starts from a place classifier (one class per square \
         of each room, <code>--place-cell</code>) trained first on its own training set, and training set 1's \
         is the place-classifier row (ours); the CNN row is a room classifier of training set 1 (with \
         <code>--init rooms</code> the Siamese networks start from room classifiers). The figures below the \
         table are the Siamese network of training set 1.</p>"
    );
    h.push_str(&crate::experiment::report::loss_figures(
        &f.experiment.cells,
        &f.out,
    )?);

    h.push_str("<h2>5. Room discrimination</h2>\n");
    let r = &f.eval.result;
    let _ = writeln!(
        h,
        "<p>{} same-room and {} different-room pairs of test images; a pair is called \"same room\" when its \
         descriptors are closer than the threshold (the paper's 0.5, and the best one). ROC AUC {:.4}.</p>",
        r.same_pairs, r.different_pairs, r.roc_auc
    );
    h.push_str(&table(&r.table_rows(c.model.arch.name())));

    h.push_str("<h2>6. Global localization</h2>\n");
    let loc = &f.localize;
    let _ = writeln!(
        h,
        "<p>Each test image takes the pose of the map image ({} images) with the nearest descriptor. Mean position \
         error per lighting condition, in the layout of the paper's comparison table:</p>",
        loc.map.images
    );
    h.push_str(&table(&localization_rows(loc)));
    for line in f.experiment.standing() {
        let _ = writeln!(h, "<p><b>{}</b></p>", escape(&line));
    }
    for m in &loc.methods {
        let name = &m.name;
        let _ = writeln!(
            h,
            "<h3>{}</h3>\n<p>{}; {} values per descriptor.</p>",
            escape(name),
            escape(&m.description),
            m.descriptor_size
        );
        let mut rows = vec![
            [
                "test set",
                "queries",
                "mean error",
                "median",
                "p90",
                "right room",
                "Recall@1 %",
            ]
            .map(String::from)
            .to_vec(),
        ];
        rows.push(rows[0].iter().map(|_| "---".into()).collect());
        let mut line = |label: String, s: &Summary| {
            rows.push(vec![
                label,
                s.queries.to_string(),
                metres(s.mean_error_m),
                metres(s.median_error_m),
                metres(s.p90_error_m),
                percent(s.room_share),
                percent(s.recall_at_1pct),
            ]);
        };
        for t in &m.tests {
            line(t.name.clone(), &t.all);
        }
        line("all".into(), &m.overall);
        h.push_str(&table(&rows));
        let part = file_part(name);
        h.push_str(&figure(
            &format!("localize/building-{part}.png"),
            &format!("{name}: test poses coloured by error, a grey line to each retrieved map pose (blue rings)"),
        ));
    }
    h.push_str(&crate::experiment::report::error_figures(
        &f.experiment.cells,
        &f.out,
    )?);
    h.push_str(
        "<p>Per-query results: <a href=\"localize/queries.csv\">localize/queries.csv</a>; every figure: \
         <a href=\"localize/localize.json\">localize/localize.json</a>.</p>\n",
    );

    h.push_str("<h2>7. Reproduce it by hand</h2>\n<p>From the folder the demo was run in (the sets stage reads <a href=\"demo-sets.json\">demo-sets.json</a>, which the demo writes):</p>\n");
    for s in &f.stages {
        let time = s
            .seconds
            .map_or("reused from an earlier run".to_string(), |t| {
                format!("{t:.1} s")
            });
        let _ = write!(
            h,
            "<h3>{} <small>({})</small></h3>\n<p>{}</p>\n<pre>",
            escape(&s.name),
            escape(&time),
            escape(&s.what)
        );
        for c in &s.commands {
            h.push_str(&escape(&shell_line(c)));
            h.push('\n');
        }
        h.push_str("</pre>\n");
    }
    h.push_str(
        "<h2>Formats and documentation</h2>\n<p>The files above are described in the repository's <code>docs/</code> \
         (architecture.md first; sets.md, unwrap.md, effects.md, shards.md, pairs.md, train.md, localize.md) and \
         their JSON Schemas in <code>schemas/</code> (sets, calibration, index, sample, pairs, train-config, metrics, \
         eval, localize, queries).</p>\n<p id=\"page-check\">page check: pending</p>\n</body></html>\n",
    );
    crate::files::write_atomic(path, h.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_escape_and_skip_the_separator() {
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
        let t = table(&[
            vec!["x".into(), "y".into()],
            vec!["---".into(), "---".into()],
            vec!["<1>".into(), "2".into()],
        ]);
        assert_eq!(
            t,
            "<table>\n<tr><th>x</th><th>y</th></tr>\n<tr><td>&lt;1&gt;</td><td>2</td></tr>\n</table>\n"
        );
    }

    #[test]
    fn the_localization_table_has_a_column_per_condition() {
        let summary = |mean: f64| crate::localize::metrics::Summary {
            queries: 1,
            mean_error_m: mean,
            median_error_m: mean,
            p90_error_m: mean,
            room_share: 1.0,
            recall_at_1pct: 1.0,
        };
        let method = crate::localize::run::MethodReport {
            name: "hog".into(),
            description: String::new(),
            descriptor_size: 1,
            map_descriptors: "computed".into(),
            seconds: 0.0,
            overall: summary(1.5),
            conditions: [
                ("cloudy".into(), summary(1.0)),
                ("night".into(), summary(2.0)),
            ]
            .into_iter()
            .collect(),
            rooms: Default::default(),
            tests: vec![],
        };
        let report = LocalizeReport {
            format: crate::formats::LOCALIZE.into(),
            map: crate::localize::run::SetInfo {
                name: "map".into(),
                path: "map.csv".into(),
                images: 1,
                rooms: Default::default(),
            },
            tests: vec![],
            recall_depth: 1,
            building: None,
            methods: vec![method],
            warnings: Vec::new(),
        };
        let rows = localization_rows(&report);
        assert_eq!(
            rows[0],
            ["Descriptor", "Global Error", "Cloudy Error", "Night Error"]
        );
        assert_eq!(rows[2], ["hog", "1.5000 m", "1.0000 m", "2.0000 m"]);
    }
}
