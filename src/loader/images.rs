//! Where images come from, by key: a shard folder (random access through its key table, one seek per
//! sample), a panorama manifest (`panoramas.csv` from `coldforge unwrap`), or a panorama manifest with
//! a plan, where sample `SOURCE-vNNN` is made on the fly exactly as `materialize` would make it (so an
//! epoch of 977,856 pairs needs no materialized set).

use crate::dataset::{KeyTable, source_of};
use crate::pairs::Pool;
use crate::plan::Plan;
use crate::{Error, Result};
use image::RgbImage;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A source of images by key.
pub enum Images {
    /// A shard folder.
    Shards {
        /// The folder.
        dir: PathBuf,
        /// Its key table.
        table: Box<KeyTable>,
    },
    /// Panorama files by key.
    Files(HashMap<String, PathBuf>),
    /// Samples made on the fly: panorama files by source key, and the plan and seed that make variants.
    Plan {
        /// Panorama files by source key.
        files: HashMap<String, PathBuf>,
        /// The plan.
        plan: Box<Plan>,
        /// The plan's seed.
        seed: u64,
    },
}

/// The panorama file of every row of a panorama manifest (column `panorama`, relative to the manifest),
/// and the pool of its rows.
fn panorama_files(set: &Path) -> Result<(HashMap<String, PathBuf>, Pool)> {
    let table = crate::manifest::Table::read(set, &["key", "room", "x", "y", "panorama"])?;
    let dir = set.parent().unwrap_or(Path::new("."));
    let mut files = HashMap::with_capacity(table.len());
    for row in 0..table.len() {
        let file = table.text(row, "panorama");
        if file.is_empty() {
            return Err(table.field_error(row, "panorama", "a panorama file"));
        }
        files.insert(table.text(row, "key").to_string(), dir.join(file));
    }
    Ok((files, Pool::from_table(&table, set)?))
}

impl Images {
    /// The images of `source` and their pool, the one way every caller chooses: with `plan`, every
    /// variant of that plan of a panorama manifest's images (`plan_seed`); else a shard folder's
    /// samples, or a panorama manifest's panoramas.
    ///
    /// # Errors
    /// A plan over a shard folder (its variants are already made), and the errors of
    /// [`Images::planned`], [`Images::shards`] and [`Images::panoramas`].
    pub fn open(source: &Path, plan: Option<Plan>, plan_seed: u64) -> Result<(Images, Pool)> {
        if !source.exists() {
            return Err(crate::pairs::missing_source(source));
        }
        match plan {
            Some(_) if source.is_dir() => Err(Error::invalid(format!(
                "{} is a shard folder, whose variants are already made: a plan makes the variants of a panorama manifest's images; drop the plan, or give the panorama manifest",
                source.display()
            ))),
            Some(plan) => Images::planned(source, plan, plan_seed),
            None if source.is_dir() => Images::shards(source),
            None => Images::panoramas(source),
        }
    }

    /// The images of a shard folder, with their pool.
    ///
    /// # Errors
    /// A missing or malformed index or `sources.csv`.
    pub fn shards(dir: &Path) -> Result<(Images, Pool)> {
        let pool = Pool::from_shards(dir)?;
        let table = Box::new(KeyTable::open(dir)?);
        Ok((
            Images::Shards {
                dir: dir.to_path_buf(),
                table,
            },
            pool,
        ))
    }

    /// The panoramas of a manifest with a `panorama` column, with their pool.
    ///
    /// # Errors
    /// A bad manifest (naming the line and column).
    pub fn panoramas(set: &Path) -> Result<(Images, Pool)> {
        let (files, pool) = panorama_files(set)?;
        Ok((Images::Files(files), pool))
    }

    /// Every variant of `plan` of every panorama of `set`, made on the fly, with their pool (keys
    /// `SOURCE-vNNN`, each with its source's room and position).
    ///
    /// # Errors
    /// A bad manifest.
    pub fn planned(set: &Path, plan: Plan, seed: u64) -> Result<(Images, Pool)> {
        let (files, sources) = panorama_files(set)?;
        let rows = sources
            .items()
            .iter()
            .map(|it| (it.key.clone(), sources.rooms[it.room].clone(), it.x, it.y))
            .collect();
        let pool = Pool::with_variants(
            &format!("{} × plan {}", set.display(), plan.name),
            rows,
            plan.variants(),
        )?;
        Ok((
            Images::Plan {
                files,
                plan: Box::new(plan),
                seed,
            },
            pool,
        ))
    }

    /// Whether `key` is one of these images (for callers that tell an unknown key from damage).
    pub fn holds(&self, key: &str) -> bool {
        match self {
            Images::Files(files) => files.contains_key(key),
            Images::Shards { table, .. } => table
                .dataset_holds(key)
                .unwrap_or_else(|| table.candidates(key).is_ok_and(|c| !c.is_empty())),
            Images::Plan { files, plan, .. } => source_of(key).is_some_and(|s| {
                files.contains_key(s)
                    && key[s.len() + 2..]
                        .parse::<usize>()
                        .is_ok_and(|v| v < plan.variants())
            }),
        }
    }

    /// The image of `key`.
    ///
    /// # Errors
    /// An unknown key, an unreadable or corrupt image (naming the file and key).
    pub fn load(&self, key: &str) -> Result<RgbImage> {
        let open = |path: &Path| -> Result<RgbImage> {
            crate::image_io::open_rgb(path)
                .map_err(|e| Error::image(path, format!("key {key}: {e}")))
        };
        match self {
            Images::Files(files) => open(
                files
                    .get(key)
                    .ok_or_else(|| unknown(key, "the panorama manifest"))?,
            ),
            Images::Shards { dir, table } => {
                let (bytes, _) = table.read(key)?;
                table
                    .header()
                    .codec
                    .decode(&bytes)
                    .map_err(|e| Error::image(dir, format!("sample {key}: {e}")))
            }
            Images::Plan { files, plan, seed } => {
                let (source, v) = source_of(key)
                    .and_then(|s| Some((s, key[s.len() + 2..].parse::<usize>().ok()?)))
                    .filter(|(_, v)| *v < plan.variants())
                    .ok_or_else(|| unknown(key, "the plan's samples (SOURCE-vNNN)"))?;
                let img = open(
                    files
                        .get(source)
                        .ok_or_else(|| unknown(key, "the panorama manifest"))?,
                )?;
                let recipe = plan.recipe(*seed, source, v, img.width(), img.height())?;
                Ok(recipe.apply(&img))
            }
        }
    }
}

fn unknown(key: &str, what: &str) -> Error {
    Error::key_not_found(key, format!("image key {key} is not in {what}"))
}
