//! `coldforge._native`: the Python binding of the coldforge library (docs/python.md). Each class wraps
//! one library type and only converts — paths and texts in, NumPy arrays and Python values out — so that
//! Python sees the same bytes, pairs and labels as the command line. The GIL is released while images
//! are read, decoded, augmented and resized. `coldforge/__init__.py` adds the Python-only parts (the
//! map-style `PairDataset`, metadata as dicts).

use coldforge::augment;
use coldforge::dataset::{self, KeyTable};
use coldforge::loader::{self, Images as LibImages, to_input, to_input_into, to_input_u8_into};
use coldforge::pairs::{self, Pool, Task};
use coldforge::plan;
use pyo3::buffer::PyBuffer;
use pyo3::exceptions::{
    PyFileNotFoundError, PyInterruptedError, PyKeyError, PyOSError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes, PyTuple};
use std::path::{Path, PathBuf};

pyo3::create_exception!(
    _native,
    DamagedDataError,
    PyValueError,
    "Data that fails its own checks (a checksum, a size, an image that does not decode): write it again from its sources."
);
pyo3::create_exception!(
    _native,
    UnsupportedError,
    PyValueError,
    "Something this build or format version of coldforge does not do (a file written by an older coldforge, a device not built in)."
);

/// A library setting as its Python argument: `kb` → `kb=`.
fn argument(setting: &str) -> String {
    format!("{setting}=")
}

/// A library error as the Python exception of its kind, with the library's message (which names the
/// file, row, field or key and what to do). The mapping is the library's kinds' (docs/python.md):
/// the binding checks nothing itself.
fn py_err(e: coldforge::Error) -> PyErr {
    use coldforge::error::{Kind, Subject};
    let message = e.render(&argument);
    match (e.kind(), e.subject()) {
        (Kind::NotFound, Some(Subject::Key(_))) => PyKeyError::new_err(message),
        (Kind::NotFound, _) => PyFileNotFoundError::new_err(message),
        (Kind::Invalid, _) => PyValueError::new_err(message),
        (Kind::Damaged, _) => DamagedDataError::new_err(message),
        (Kind::Unsupported, _) => UnsupportedError::new_err(message),
        (Kind::Io, _) => PyOSError::new_err(message),
        (Kind::Interrupted, _) => PyInterruptedError::new_err(message),
    }
}

// Arrays cross through NumPy's own Python API (`frombuffer` out, the buffer protocol in) rather than a
// Rust NumPy crate: one copy each way, and the extension shares every compiled dependency with the
// library's own build.

/// `data` (native-endian elements of `dtype`) as a writable NumPy array of `shape`.
fn to_array<'py>(
    py: Python<'py>,
    data: &[u8],
    shape: &[usize],
    dtype: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let buffer = PyByteArray::new(py, data);
    py.import("numpy")?
        .call_method1("frombuffer", (buffer, dtype))?
        .call_method1("reshape", (PyTuple::new(py, shape)?,))
}

/// An image as an H × W × 3 uint8 array.
fn image_array<'py>(py: Python<'py>, img: &image::RgbImage) -> PyResult<Bound<'py, PyAny>> {
    let (w, h) = img.dimensions();
    to_array(py, img.as_raw(), &[h as usize, w as usize, 3], "uint8")
}

/// float32 values as an array of `shape`.
fn f32_array<'py>(py: Python<'py>, values: &[f32], shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    // SAFETY: the slice covers exactly the values' bytes; f32 has no padding, and NumPy's "float32" is
    // native-endian, as the values are.
    let bytes = unsafe {
        std::slice::from_raw_parts(values.as_ptr().cast::<u8>(), std::mem::size_of_val(values))
    };
    to_array(py, bytes, shape, "float32")
}

/// Runs `work` on a thread of its own while this thread checks for signals between waits of a fifth of a
/// second (the GIL released while it waits): Ctrl-C raises KeyboardInterrupt within that time, and the
/// work's `stop` flag is set so that it ends early (its result is dropped).
fn interruptible<T: Send + 'static>(
    py: Python<'_>,
    work: impl FnOnce(&std::sync::atomic::AtomicBool) -> T + Send + 'static,
) -> PyResult<T> {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::mpsc::RecvTimeoutError;
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let flag = std::sync::Arc::clone(&stop);
    let (sender, receiver) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = sender.send(work(&flag));
    });
    // In a mutex only so that the waiting closure may be sent across the GIL's release (a receiver is
    // not Sync); nothing else takes it.
    let receiver = std::sync::Mutex::new(receiver);
    loop {
        let waited = py.detach(|| {
            receiver
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .recv_timeout(std::time::Duration::from_millis(200))
        });
        match waited {
            Ok(value) => return Ok(value),
            Err(RecvTimeoutError::Timeout) => {
                if let Err(interrupted) = py.check_signals() {
                    stop.store(true, Ordering::Relaxed);
                    return Err(interrupted);
                }
            }
            Err(RecvTimeoutError::Disconnected) => {
                return Err(pyo3::exceptions::PyRuntimeError::new_err(
                    "coldforge's worker thread failed (a bug: please report it with the call that caused it)",
                ));
            }
        }
    }
}

/// Whether `value` is a torch tensor (without importing torch when it was not imported).
fn is_torch_tensor(value: &Bound<'_, PyAny>) -> PyResult<bool> {
    let py = value.py();
    let modules = py.import("sys")?.getattr("modules")?;
    match modules.get_item("torch") {
        Ok(torch) => value.is_instance(&torch.getattr("Tensor")?),
        Err(_) => Ok(false),
    }
}

/// A NumPy H × W × 3 uint8 array (any strides) as an image, or a `TypeError` saying what was given.
/// The array's memory is read through the buffer protocol: one copy, into the image.
fn from_array(array: &Bound<'_, PyAny>) -> PyResult<image::RgbImage> {
    let py = array.py();
    let ndarray = py.import("numpy")?.getattr("ndarray")?;
    if !array.is_instance(&ndarray)? {
        let given = array
            .get_type()
            .name()
            .map_or_else(|_| "an object".into(), |n| n.to_string());
        return Err(PyTypeError::new_err(format!(
            "expected a NumPy array of shape (H, W, 3) and dtype uint8, got {given}"
        )));
    }
    let wrong = || -> PyResult<PyErr> {
        let shape: Vec<usize> = array.getattr("shape")?.extract()?;
        let dtype = array.getattr("dtype")?.str()?.to_string();
        Ok(PyTypeError::new_err(format!(
            "expected a NumPy array of shape (H, W, 3) and dtype uint8, got shape {shape:?} and dtype {dtype}"
        )))
    };
    // A buffer of another element type (or none) is the wrong dtype, said in NumPy's words.
    let Ok(buffer) = PyBuffer::<u8>::get(array) else {
        return Err(wrong()?);
    };
    let shape = buffer.shape();
    if shape.len() != 3 || shape[2] != 3 {
        return Err(wrong()?);
    }
    let (h, w) = (shape[0], shape[1]);
    let (Ok(h32), Ok(w32)) = (u32::try_from(h), u32::try_from(w)) else {
        return Err(PyValueError::new_err(format!(
            "an image of shape {shape:?} is too large"
        )));
    };
    if h == 0 || w == 0 {
        return Err(PyValueError::new_err(format!(
            "an image of shape {shape:?} has no pixels"
        )));
    }
    // `to_vec` gives C order whatever the strides.
    let data = buffer.to_vec(py)?;
    Ok(image::RgbImage::from_raw(w32, h32, data).expect("the shape was checked"))
}

/// A shard folder (`coldforge materialize`), read by key through its key table (`index.keys`): a few
/// positioned reads and one seek per sample, whatever the folder's size. Pickles as its path (the table
/// is opened again where it is unpickled, so each DataLoader worker process opens its own).
#[pyclass(module = "coldforge._native", frozen)]
struct Shards {
    dir: PathBuf,
    table: KeyTable,
}

impl Shards {
    /// Sample `key`: KeyError for a key the dataset does not hold; ValueError (naming the file) for one
    /// it holds that cannot be read — a damaged table or shard is never taken for a missing key.
    fn read(&self, py: Python<'_>, key: &str) -> PyResult<(Vec<u8>, Vec<u8>)> {
        let table = &self.table;
        py.detach(|| table.read(key)).map_err(py_err)
    }
}

#[pymethods]
impl Shards {
    /// Opens the shard folder `path`: its `index.json` (format version and totals) and its key table's
    /// header are read and checked now.
    #[new]
    fn new(path: PathBuf) -> PyResult<Self> {
        // The index first: a folder that is not a shard folder at all is named by its index.json.
        dataset::read_index(&path).map_err(py_err)?;
        let table = KeyTable::open(&path).map_err(py_err)?;
        Ok(Shards { dir: path, table })
    }

    /// The folder.
    #[getter]
    fn path(&self) -> PathBuf {
        self.dir.clone()
    }

    fn __len__(&self) -> usize {
        self.table.len() as usize
    }

    fn __contains__(&self, py: Python<'_>, key: &str) -> PyResult<bool> {
        py.detach(|| self.table.contains(key)).map_err(py_err)
    }

    /// Every key, sorted (made from `materialize.json`: the dataset's sources × variants).
    fn keys(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        let config = py
            .detach(|| dataset::read_config(&self.dir))
            .map_err(py_err)?;
        Ok(py.detach(|| config.keys()))
    }

    /// The folder's dataset: `materialize.json` as JSON text.
    fn config_json(&self) -> PyResult<String> {
        let config = dataset::read_config(&self.dir).map_err(py_err)?;
        Ok(serde_json::to_string(&config).expect("a config serializes"))
    }

    /// Sample `key`: its decoded image (H × W × 3 uint8) and its metadata (`KEY.json`, as bytes).
    fn get<'py>(
        &self,
        py: Python<'py>,
        key: &str,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyBytes>)> {
        let (bytes, json) = self.read(py, key)?;
        let codec = self.table.header().codec;
        let img = py.detach(|| codec.decode(&bytes)).map_err(|e| {
            PyValueError::new_err(format!("{}: sample {key}: {e}", self.dir.display()))
        })?;
        Ok((image_array(py, &img)?, PyBytes::new(py, &json)))
    }

    /// The stored image bytes of `key` (JPEG, PNG or .npy), exactly as `coldforge get` writes them.
    fn raw<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyBytes>> {
        let (bytes, _) = self.read(py, key)?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// Checks every shard and sample as `coldforge verify` does; returns the problems as (shard, key or
    /// None, problem) — empty when the folder is sound.
    ///
    /// Ctrl-C interrupts it within a fifth of a second (KeyboardInterrupt).
    fn verify(&self, py: Python<'_>) -> PyResult<Vec<(String, Option<String>, String)>> {
        let dir = self.dir.clone();
        let problems = interruptible(py, move |stop| {
            let index = dataset::read_index(&dir)?;
            Ok::<_, coldforge::Error>(dataset::verify_until(
                &dir,
                &index,
                &coldforge::progress::Silent,
                stop,
            ))
        })?;
        // None only when stopped, which `interruptible` has already raised.
        Ok(problems
            .map_err(py_err)?
            .unwrap_or_default()
            .into_iter()
            .map(|p| (p.shard, p.key, p.problem))
            .collect())
    }

    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let path = slf.get().dir.clone();
        Ok((slf.get_type().into_any(), PyTuple::new(slf.py(), [path])?))
    }

    fn __repr__(&self) -> String {
        format!("Shards({:?})", self.dir.display().to_string())
    }
}

/// Images by key from any source the trainer takes — a shard folder, a panorama manifest, or a
/// panorama manifest with a plan (variants made on the fly, as `materialize` makes them) — and their
/// network inputs.
#[pyclass(module = "coldforge._native", frozen)]
struct Images {
    images: LibImages,
    /// The constructor's arguments, which it pickles as.
    source: PathBuf,
    plan: Option<String>,
    plan_seed: u64,
}

#[pymethods]
impl Images {
    /// Opens `source` (a shard folder or a panorama manifest; with `plan`, every variant of that plan —
    /// `paper`, `small` or a plan file — of every panorama, under `plan_seed`).
    #[new]
    #[pyo3(signature = (source, plan=None, plan_seed=1))]
    fn new(source: PathBuf, plan: Option<&str>, plan_seed: i128) -> PyResult<Self> {
        let plan_seed = whole("plan_seed", plan_seed)?;
        let (images, _) = open_images(&source, plan, plan_seed)?;
        Ok(Images {
            images,
            source,
            plan: plan.map(str::to_string),
            plan_seed,
        })
    }

    /// Pickles as its arguments (a DataLoader worker reopens the source).
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let me = slf.get();
        let args = (me.source.clone(), me.plan.clone(), me.plan_seed).into_pyobject(slf.py())?;
        Ok((slf.get_type().into_any(), args))
    }

    /// The image of `key` (H × W × 3 uint8). A key the source does not hold raises KeyError.
    fn load<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        let img = py.detach(|| self.images.load(key)).map_err(py_err)?;
        image_array(py, &img)
    }

    /// The network input of `key`: 3 × H × W float32 in [0, 1] at `size` (H, W), area-averaged, with
    /// ImageNet normalisation when `imagenet` — the trainer's own conversion.
    #[pyo3(signature = (key, size, imagenet=false))]
    fn input<'py>(
        &self,
        py: Python<'py>,
        key: &str,
        size: (usize, usize),
        imagenet: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (h, w) = check_size(size)?;
        let data = py
            .detach(|| {
                self.images
                    .load(key)
                    .map(|img| to_input(&img, h, w, imagenet))
            })
            .map_err(py_err)?;
        f32_array(py, &data, &[3, h, w])
    }

    /// The network inputs of `keys` as one N × 3 × H × W array (a batch): float32 as `input` gives, or
    /// with `uint8` the same area average rounded to bytes (no normalisation: convert where the batch
    /// is used). Each distinct key is read and decoded once, with the GIL released throughout, straight
    /// into the returned array's memory.
    #[pyo3(signature = (keys, size, imagenet=false, uint8=false))]
    fn inputs<'py>(
        &self,
        py: Python<'py>,
        keys: Vec<String>,
        size: (usize, usize),
        imagenet: bool,
        uint8: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (h, w) = check_size(size)?;
        if uint8 && imagenet {
            return Err(PyValueError::new_err(
                "imagenet=True normalises to floats: it cannot be given with uint8=True (normalise the bytes where you convert them)",
            ));
        }
        let per = 3 * h * w;
        let width = if uint8 { 1 } else { 4 };
        let len = keys
            .len()
            .checked_mul(per * width)
            .ok_or_else(|| PyValueError::new_err("the batch is too large"))?;
        let mut failure = None;
        let mut interrupted = None;
        let buffer = PyByteArray::new_with(py, len, |bytes| {
            failure = py
                .detach(|| self.fill(&keys, (h, w), imagenet, uint8, bytes, &mut interrupted))
                .err();
            Ok(())
        })?;
        if let Some(signal) = interrupted {
            return Err(signal);
        }
        if let Some(e) = failure {
            return Err(py_err(e));
        }
        let shape = PyTuple::new(py, [keys.len(), 3, h, w])?;
        py.import("numpy")?
            .call_method1(
                "frombuffer",
                (buffer, if uint8 { "uint8" } else { "float32" }),
            )?
            .call_method1("reshape", (shape,))
    }
}

impl Images {
    /// Writes the input of each key of `keys` into its slot of `bytes` (3 × h × w values each, float32
    /// or with `uint8` bytes).
    fn fill(
        &self,
        keys: &[String],
        (h, w): (usize, usize),
        imagenet: bool,
        uint8: bool,
        bytes: &mut [u8],
        interrupted: &mut Option<PyErr>,
    ) -> coldforge::Result<()> {
        if uint8 {
            return self.fill_slots(keys, 3 * h * w, bytes, interrupted, |img, slot| {
                to_input_u8_into(img, h, w, slot)
            });
        }
        // SAFETY (of align_to_mut): any bit pattern is a valid f32; the prefix check below rules out a
        // misaligned buffer (bytearrays come from malloc, aligned for any scalar).
        let (prefix, values, _) = unsafe { bytes.align_to_mut::<f32>() };
        if !prefix.is_empty() {
            return Err(coldforge::Error::invalid(
                "internal: the batch buffer is not aligned for float32",
            ));
        }
        self.fill_slots(keys, 3 * h * w, values, interrupted, |img, slot| {
            to_input_into(img, h, w, imagenet, slot)
        })
    }

    /// Slot `i` of `out` (`per` values each) gets `convert` of key `i`'s image; each distinct key is
    /// decoded once and its slot copied to the later ones that name it. Every tenth of a second it takes
    /// the GIL for a moment to check for signals: a Ctrl-C is put in `interrupted` and the filling stops.
    fn fill_slots<T: Copy>(
        &self,
        keys: &[String],
        per: usize,
        out: &mut [T],
        interrupted: &mut Option<PyErr>,
        convert: impl Fn(&image::RgbImage, &mut [T]),
    ) -> coldforge::Result<()> {
        let mut first: std::collections::HashMap<&str, usize> = std::collections::HashMap::new();
        let mut checked = std::time::Instant::now();
        for (slot, key) in keys.iter().enumerate() {
            if checked.elapsed() > std::time::Duration::from_millis(100) {
                checked = std::time::Instant::now();
                if let Err(signal) = Python::attach(|py| py.check_signals()) {
                    *interrupted = Some(signal);
                    return Ok(());
                }
            }
            if let Some(&earlier) = first.get(key.as_str()) {
                out.copy_within(earlier * per..(earlier + 1) * per, slot * per);
                continue;
            }
            convert(
                &self.images.load(key)?,
                &mut out[slot * per..(slot + 1) * per],
            );
            first.insert(key, slot);
        }
        Ok(())
    }
}

/// Argument `name` (taken as any Python int, so PyO3's own error for another type names the argument)
/// as a whole number ≥ 0: ValueError naming it for a negative or too large one (rather than a bare
/// OverflowError).
fn whole(name: &str, value: i128) -> PyResult<u64> {
    u64::try_from(value).map_err(|_| {
        PyValueError::new_err(if value < 0 {
            format!("{name}={value}: give a number ≥ 0")
        } else {
            format!("{name}={value}: too large")
        })
    })
}

fn check_size((h, w): (usize, usize)) -> PyResult<(usize, usize)> {
    if h == 0 || w == 0 || h > 8192 || w > 8192 {
        return Err(PyValueError::new_err(format!(
            "size ({h}, {w}): give (H, W) with each side from 1 to 8192"
        )));
    }
    Ok((h, w))
}

fn open_images(source: &Path, plan: Option<&str>, plan_seed: u64) -> PyResult<(LibImages, Pool)> {
    let plan = plan.map(load_plan).transpose()?;
    LibImages::open(source, plan, plan_seed).map_err(py_err)
}

/// A task's name as the library's task, or a ValueError naming both.
fn parse_task(task: &str) -> PyResult<Task> {
    match task {
        "room" => Ok(Task::Room),
        "pose" => Ok(Task::Pose),
        other => Err(PyValueError::new_err(format!(
            "task `{other}`: use \"room\" or \"pose\""
        ))),
    }
}

fn load_plan(name: &str) -> PyResult<plan::Plan> {
    plan::Plan::resolve(name).map_err(py_err)
}

/// Labelled pairs exactly as `coldforge pairs` draws them, over a set manifest or a shard folder.
#[pyclass(module = "coldforge._native", frozen)]
struct PairSampler {
    /// Shared with the thread an interruptible call runs on.
    sampler: std::sync::Arc<pairs::PairSampler>,
    k_b_from: String,
}

#[pymethods]
impl PairSampler {
    /// `task`: "room" (0 same room, 1 different) or "pose" (distance / K_b within a room, 1 across);
    /// `same`: share of same-room pairs; `kb`: K_b in metres (default: the building's recorded one);
    /// `count`: pairs per epoch (default: the images of `source`); `with_`: draw second images there.
    #[new]
    #[pyo3(signature = (source, task="room", same=0.5, seed=0, kb=None, count=None, with_=None, allow_self=false, plan=None, plan_seed=1))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        source: PathBuf,
        task: &str,
        same: f64,
        seed: u64,
        kb: Option<f64>,
        count: Option<usize>,
        with_: Option<PathBuf>,
        allow_self: bool,
        plan: Option<&str>,
        plan_seed: u64,
    ) -> PyResult<Self> {
        let task = parse_task(task)?;
        let pool = |p: &Path| -> PyResult<Pool> {
            match plan {
                Some(name) => Ok(open_images(p, Some(name), plan_seed)?.1),
                None => Pool::open(p).map_err(py_err),
            }
        };
        let first = pool(&source)?;
        let second = with_.as_deref().map(pool).transpose()?;
        let request = pairs::list::PairRequest {
            task,
            same,
            kb,
            count,
            seed,
            allow_self,
        };
        let drawn = request.sampler(&source, first, second).map_err(py_err)?;
        Ok(PairSampler {
            sampler: std::sync::Arc::new(drawn.sampler),
            k_b_from: drawn.k_b_from,
        })
    }

    /// Pairs per epoch.
    fn __len__(&self) -> usize {
        self.sampler.config().count
    }

    /// K_b (m) that pose labels are divided by.
    #[getter]
    fn k_b(&self) -> f64 {
        self.sampler.config().k_b
    }

    /// Where K_b came from.
    #[getter]
    fn k_b_from(&self) -> String {
        self.k_b_from.clone()
    }

    /// Epoch `epoch`'s pairs: (a_key, b_key, label), in `coldforge pairs`'s order. Ctrl-C interrupts it
    /// within a fifth of a second.
    fn epoch(&self, py: Python<'_>, epoch: u64) -> PyResult<Vec<(String, String, f64)>> {
        let sampler = std::sync::Arc::clone(&self.sampler);
        interruptible(py, move |stop| {
            let (a, b) = (sampler.first(), sampler.second());
            sampler
                .epoch(epoch)
                .take_while(|_| !stop.load(std::sync::atomic::Ordering::Relaxed))
                .map(|p| (a.key(p.a).into_owned(), b.key(p.b).into_owned(), p.label))
                .collect()
        })
    }

    /// Epoch `epoch`'s pairs as three arrays: first and second image indices into `keys(0)` and
    /// `keys(1)`, and labels (float64) — for samplers of millions of pairs. Ctrl-C interrupts it within a
    /// fifth of a second.
    #[allow(clippy::type_complexity)]
    fn epoch_arrays<'py>(
        &self,
        py: Python<'py>,
        epoch: u64,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let sampler = std::sync::Arc::clone(&self.sampler);
        let pairs: Vec<pairs::Pair> = interruptible(py, move |stop| {
            sampler
                .epoch(epoch)
                .take_while(|_| !stop.load(std::sync::atomic::Ordering::Relaxed))
                .collect()
        })?;
        let n = [pairs.len()];
        let bytes =
            |f: &dyn Fn(&pairs::Pair) -> [u8; 8]| -> Vec<u8> { pairs.iter().flat_map(f).collect() };
        Ok((
            to_array(py, &bytes(&|p| (p.a as u64).to_ne_bytes()), &n, "uint64")?,
            to_array(py, &bytes(&|p| (p.b as u64).to_ne_bytes()), &n, "uint64")?,
            to_array(py, &bytes(&|p| p.label.to_ne_bytes()), &n, "float64")?,
        ))
    }

    /// The image keys of the first (`which=0`) or second (`which=1`) pool, in index order.
    #[pyo3(signature = (which=0))]
    fn keys(&self, which: usize) -> PyResult<Vec<String>> {
        let pool = match which {
            0 => self.sampler.first(),
            1 => self.sampler.second(),
            _ => {
                return Err(PyValueError::new_err(
                    "which: 0 (first images) or 1 (second)",
                ));
            }
        };
        Ok((0..pool.len()).map(|j| pool.key(j).into_owned()).collect())
    }
}

/// A batch's memory, lent to Python: NumPy arrays read it in place, and the loader reuses it once
/// every array over it is gone.
#[pyclass(module = "coldforge._native", frozen)]
struct BatchMemory {
    batch: std::sync::Arc<LentBatch>,
    /// 0: first images, 1: second images, 2: labels.
    part: u8,
    /// Bytes of one image.
    per: usize,
}

/// A lent batch that Python may write into through its arrays (it is theirs alone until they go).
struct LentBatch(std::cell::UnsafeCell<loader::Lent>);

// SAFETY: the batch is touched only through the raw pointers Python's arrays hold, after the loader
// handed it over; Rust reads nothing of it until the last `BatchMemory` drops it.
unsafe impl Sync for LentBatch {}
unsafe impl Send for LentBatch {}

impl BatchMemory {
    /// The part's bytes in use: (pointer, length).
    fn span(&self) -> (*mut u8, usize) {
        // SAFETY: see `LentBatch`.
        let batch = unsafe { &mut *self.batch.0.get() };
        let len = batch.len;
        let labels = batch.labels.len();
        let (whole, used): (&mut [u8], usize) = match self.part {
            0 => (batch.a.as_bytes_mut(), len * self.per),
            1 => (batch.b.as_bytes_mut(), len * self.per),
            _ => (bytemuck::cast_slice_mut(&mut batch.labels[..]), labels * 4),
        };
        (whole.as_mut_ptr(), used.min(whole.len()))
    }
}

#[pymethods]
impl BatchMemory {
    unsafe fn __getbuffer__(
        slf: Bound<'_, Self>,
        view: *mut pyo3::ffi::Py_buffer,
        flags: std::os::raw::c_int,
    ) -> PyResult<()> {
        let (ptr, len) = slf.get().span();
        // SAFETY: `view` is CPython's; the memory lives as long as `slf`, which the view references.
        let filled = unsafe {
            pyo3::ffi::PyBuffer_FillInfo(
                view,
                slf.as_ptr(),
                ptr.cast(),
                len as pyo3::ffi::Py_ssize_t,
                0,
                flags,
            )
        };
        if filled == -1 {
            return Err(PyErr::fetch(slf.py()));
        }
        Ok(())
    }

    unsafe fn __releasebuffer__(&self, _view: *mut pyo3::ffi::Py_buffer) {}
}

/// Batches of labelled pairs made by the library's threads (the trainer's own loader), handed to
/// Python without a copy. `coldforge.PairLoader` wraps it.
#[pyclass(module = "coldforge._native")]
struct PairLoader {
    sampler: std::sync::Arc<pairs::PairSampler>,
    images: std::sync::Arc<(LibImages, Option<LibImages>)>,
    k_b_from: String,
    epoch: u64,
    input: loader::InputSpec,
    dtype: loader::Dtype,
    part: loader::Part,
    threads: usize,
    prefetch: usize,
    /// The running epoch's ring.
    ring: Option<loader::Ring<loader::PairBatches>>,
    /// Decoded images kept across epochs (`cache="decoded"`).
    cache: Option<std::sync::Arc<loader::DecodedCache>>,
}

#[pymethods]
impl PairLoader {
    #[new]
    #[pyo3(signature = (source, task, same, seed, epoch, batch_size, size, dtype, imagenet, plan, plan_seed, kb, count, rank, world_size, drop_last, threads, prefetch, skip_bad_samples, cache, cache_bytes))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        source: PathBuf,
        task: &str,
        same: f64,
        seed: u64,
        epoch: u64,
        batch_size: usize,
        size: (usize, usize),
        dtype: &str,
        imagenet: bool,
        plan: Option<&str>,
        plan_seed: u64,
        kb: Option<f64>,
        count: Option<usize>,
        rank: usize,
        world_size: usize,
        drop_last: bool,
        threads: Option<usize>,
        prefetch: usize,
        skip_bad_samples: bool,
        cache: Option<&str>,
        cache_bytes: u64,
    ) -> PyResult<Self> {
        let cache = match cache {
            None => None,
            Some("decoded") => Some(std::sync::Arc::new(loader::DecodedCache::new(cache_bytes))),
            Some(other) => {
                return Err(PyValueError::new_err(format!(
                    "cache {other:?}: give None or \"decoded\""
                )));
            }
        };
        let task = parse_task(task)?;
        let dtype = match dtype {
            "float32" => loader::Dtype::F32,
            "uint8" if imagenet => {
                return Err(PyValueError::new_err(
                    "imagenet=True normalises to floats: give dtype='float32' with it",
                ));
            }
            "uint8" => loader::Dtype::U8,
            other => {
                return Err(PyValueError::new_err(format!(
                    "dtype {other:?}: give 'float32' or 'uint8'"
                )));
            }
        };
        let (h, w) = check_size(size)?;
        let part = loader::Part {
            rank,
            world_size,
            batch: batch_size,
            drop_last,
        };
        part.check().map_err(py_err)?;
        if prefetch == 0 || threads == Some(0) {
            return Err(PyValueError::new_err(
                "threads and prefetch: give at least 1 (threads=None: one per core)",
            ));
        }
        let (images, pool) = open_images(&source, plan, plan_seed)?;
        let request = pairs::list::PairRequest {
            task,
            same,
            kb,
            count,
            seed,
            allow_self: false,
        };
        let drawn = py
            .detach(|| request.sampler(&source, pool, None))
            .map_err(py_err)?;
        Ok(PairLoader {
            sampler: std::sync::Arc::new(drawn.sampler),
            images: std::sync::Arc::new((images, None)),
            k_b_from: drawn.k_b_from,
            epoch,
            input: loader::InputSpec {
                h,
                w,
                imagenet,
                skip_bad: skip_bad_samples,
            },
            dtype,
            part,
            threads: threads.unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(2, std::num::NonZero::get)
            }),
            prefetch,
            ring: None,
            cache,
        })
    }

    /// Batches of the current epoch for this rank.
    fn __len__(&self) -> usize {
        self.part.batches(self.sampler.config().count)
    }

    /// Moves to epoch `epoch` (the next iteration draws its pairs); stops a running one.
    fn set_epoch(&mut self, epoch: u64) {
        self.ring = None;
        self.epoch = epoch;
    }

    #[getter]
    fn epoch(&self) -> u64 {
        self.epoch
    }

    #[getter]
    fn k_b(&self) -> f64 {
        self.sampler.config().k_b
    }

    #[getter]
    fn k_b_from(&self) -> String {
        self.k_b_from.clone()
    }

    /// Starts the current epoch's batches (stopping any that ran).
    fn start(&mut self, py: Python<'_>) {
        self.ring = None;
        let (sampler, images) = (
            std::sync::Arc::clone(&self.sampler),
            std::sync::Arc::clone(&self.images),
        );
        let (epoch, part, input, dtype) = (self.epoch, self.part, self.input, self.dtype);
        // Every thread may be making a batch while `prefetch` made ones wait for the loop.
        let (threads, ahead) = (self.threads, self.prefetch + self.threads);
        let cache = self.cache.clone();
        self.ring = Some(py.detach(move || {
            let pairs = loader::epoch_pairs(&sampler, epoch, part, 0);
            let batches =
                loader::PairBatches::new(sampler, images, pairs, part.batch, input, dtype);
            let batches = match cache {
                Some(cache) => batches.with_cache(cache),
                None => batches,
            };
            loader::Ring::start(batches, threads, ahead)
        }));
    }

    /// Stops the running epoch's threads (they finish the batch each is making) and frees its buffers
    /// but those Python still holds.
    fn stop(&mut self, py: Python<'_>) {
        let ring = self.ring.take();
        py.detach(move || drop(ring));
    }

    /// The next batch of the running epoch: (first images, second images, labels, skipped) as
    /// memory objects over the batch (with its row count), or None at the end. Ctrl-C interrupts the
    /// wait within a tenth of a second.
    #[allow(clippy::type_complexity)]
    fn next_batch(
        &mut self,
        py: Python<'_>,
    ) -> PyResult<
        Option<(
            BatchMemory,
            BatchMemory,
            BatchMemory,
            usize,
            Vec<(String, String)>,
        )>,
    > {
        loop {
            let Some(ring) = self.ring.as_mut() else {
                return Ok(None);
            };
            let next = py.detach(|| ring.next_batch_within(std::time::Duration::from_millis(100)));
            match next {
                loader::Next::Batch(Ok(lent)) => {
                    let (len, skipped) = (lent.len, lent.skipped.clone());
                    let batch = std::sync::Arc::new(LentBatch(std::cell::UnsafeCell::new(lent)));
                    let width = if self.dtype == loader::Dtype::U8 {
                        1
                    } else {
                        4
                    };
                    let per = self.input.per_image() * width;
                    let memory = |part| BatchMemory {
                        batch: std::sync::Arc::clone(&batch),
                        part,
                        per,
                    };
                    return Ok(Some((memory(0), memory(1), memory(2), len, skipped)));
                }
                loader::Next::Batch(Err(e)) => {
                    self.stop(py);
                    return Err(py_err(e));
                }
                loader::Next::End => {
                    self.stop(py);
                    return Ok(None);
                }
                loader::Next::NotYet => {
                    if let Err(interrupted) = py.check_signals() {
                        self.stop(py);
                        return Err(interrupted);
                    }
                }
            }
        }
    }

    /// (images, bytes) the decoded cache holds; (0, 0) without one.
    fn cached(&self) -> (usize, u64) {
        self.cache
            .as_ref()
            .map_or((0, 0), |c| (c.images(), c.bytes()))
    }

    /// Buffers the running epoch's ring has made (the prefetch depth plus those Python holds, at most).
    fn buffers(&self) -> usize {
        self.ring.as_ref().map_or(0, loader::Ring::buffers)
    }

    /// The keys and labels of the current epoch's pairs for this rank, in batch order.
    fn pairs(&self, py: Python<'_>) -> Vec<(String, String, f64)> {
        let (sampler, epoch, part) = (std::sync::Arc::clone(&self.sampler), self.epoch, self.part);
        py.detach(move || {
            let (a, b) = (sampler.first(), sampler.second());
            loader::epoch_pairs(&sampler, epoch, part, 0)
                .iter()
                .map(|p| (a.key(p.a).into_owned(), b.key(p.b).into_owned(), p.label))
                .collect()
        })
    }
}

/// A recipe of effects (`"brightness(-50); rotate(115)"`), applied bit-exactly as `coldforge apply`
/// applies it.
#[pyclass(module = "coldforge._native", frozen)]
struct Recipe {
    recipe: augment::Recipe,
}

#[pymethods]
impl Recipe {
    /// Parses recipe text (docs/effects.md gives every effect and its parameters).
    #[new]
    fn new(text: &str) -> PyResult<Self> {
        augment::Recipe::parse(text)
            .map(|recipe| Recipe { recipe })
            .map_err(|e| PyValueError::new_err(format!("recipe `{text}`: {e}")))
    }

    /// Parses recipe text (the same as the constructor).
    #[staticmethod]
    fn parse(text: &str) -> PyResult<Self> {
        Recipe::new(text)
    }

    /// The recipe as JSON (`schemas/recipe.schema.json`), as `apply --recipe-json` reads it.
    fn to_json(&self) -> String {
        serde_json::to_string(&self.recipe).expect("a recipe serializes")
    }

    /// Applies the recipe to an H × W × 3 uint8 array, or a CPU torch tensor of that shape and dtype;
    /// returns a new one of the same kind.
    fn __call__<'py>(
        &self,
        py: Python<'py>,
        image: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let tensor = is_torch_tensor(image)?;
        let array = if tensor {
            image.call_method0("numpy").map_err(|e| {
                PyTypeError::new_err(format!(
                    "a torch tensor is read as a NumPy array, which this one cannot give ({e}): move it to the CPU and detach it first"
                ))
            })?
        } else {
            image.clone()
        };
        // In place on the one copy `from_array` made.
        let mut img = from_array(&array)?;
        py.detach(|| self.recipe.apply_mut(&mut img));
        let out = image_array(py, &img)?;
        if tensor {
            return py.import("torch")?.call_method1("from_numpy", (out,));
        }
        Ok(out)
    }

    fn __hash__(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        self.recipe.to_string().hash(&mut h);
        h.finish()
    }

    fn __str__(&self) -> String {
        self.recipe.to_string()
    }

    fn __repr__(&self) -> String {
        format!("Recipe({:?})", self.recipe.to_string())
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.recipe == other.recipe
    }

    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let text = slf.get().recipe.to_string();
        Ok((slf.get_type().into_any(), PyTuple::new(slf.py(), [text])?))
    }
}

/// An augmentation plan (`paper`, `small`, or a plan file): the recipe of each variant of each source.
#[pyclass(module = "coldforge._native", frozen)]
struct Plan {
    plan: plan::Plan,
    spec: String,
}

#[pymethods]
impl Plan {
    /// `spec`: a preset name (`paper`, `small`) or a plan file (JSON).
    #[new]
    fn new(spec: &str) -> PyResult<Self> {
        Ok(Plan {
            plan: load_plan(spec)?,
            spec: spec.to_string(),
        })
    }

    /// The plan's name.
    #[getter]
    fn name(&self) -> String {
        self.plan.name.clone()
    }

    /// Variants per source.
    fn variants(&self) -> usize {
        self.plan.variants()
    }

    fn __len__(&self) -> usize {
        self.plan.variants()
    }

    /// The recipe of variant `variant` of `source_key` under `seed` (materialize's `--seed`, default 1)
    /// for an image of `size` (H, W): the one `materialize` applies and `get --regenerate` checks.
    #[pyo3(signature = (source_key, variant, seed=1, size=(128, 512)))]
    fn recipe(
        &self,
        source_key: &str,
        variant: i128,
        seed: i128,
        size: (usize, usize),
    ) -> PyResult<Recipe> {
        let variant = usize::try_from(whole("variant", variant)?)
            .map_err(|_| PyValueError::new_err("variant: too large"))?;
        let seed = whole("seed", seed)?;
        let (h, w) = check_size(size)?;
        self.plan
            .recipe(seed, source_key, variant, w as u32, h as u32)
            .map(|recipe| Recipe { recipe })
            .map_err(|e| PyValueError::new_err(format!("plan {}: {e}", self.plan.name)))
    }

    fn __repr__(&self) -> String {
        format!("Plan({:?})", self.spec)
    }

    /// Plans compare by value (name, description, templates and counts), whatever file they came from.
    fn __eq__(&self, other: &Self) -> bool {
        self.plan == other.plan
    }

    fn __hash__(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        serde_json::to_string(&self.plan)
            .expect("a plan serializes")
            .hash(&mut h);
        h.finish()
    }

    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let spec = slf.get().spec.clone();
        Ok((slf.get_type().into_any(), PyTuple::new(slf.py(), [spec])?))
    }
}

/// At import, glibc is told to keep freed image-sized buffers in the heap (mmap only above 32 MiB, trim
/// only above 256 MiB of free top), as the coldforge binary does: each image read allocates and frees
/// a few buffers of 0.2–0.8 MB, and returning them to the system after every call made each call fault
/// its pages in again — half the time of a 128 × 512 input (docs/python.md). `COLDFORGE_MALLOPT=0`
/// before the import leaves the allocator as it is.
fn keep_freed_memory() {
    if std::env::var_os("COLDFORGE_MALLOPT").is_some_and(|v| v == "0") {
        return;
    }
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt changes allocator tunables only; glibc takes the main arena's lock for it.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
    }
}

/// The native part of the `coldforge` package.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    keep_freed_memory();
    m.add_class::<Shards>()?;
    m.add_class::<Images>()?;
    m.add_class::<PairSampler>()?;
    m.add_class::<PairLoader>()?;
    m.add_class::<BatchMemory>()?;
    m.add_class::<Recipe>()?;
    m.add_class::<Plan>()?;
    m.add("DamagedDataError", m.py().get_type::<DamagedDataError>())?;
    m.add("UnsupportedError", m.py().get_type::<UnsupportedError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
