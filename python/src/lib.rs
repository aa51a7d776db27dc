//! `springride._native`: the Rust side of the `springride` Python package. Each call takes
//! its settings as the CLI's analysis does (config file or `[analysis]` dict, then the keyword
//! overrides as the application layer's typed `AnalysisOverrides`, with the CLI's messages),
//! releases the GIL and runs the library's `analyze` chain. Results cross as an Arrow IPC
//! stream of the long table (see `springride::report::table`).

use std::io::{self, BufReader, Cursor, Read};
use std::path::{Path, PathBuf};

use anyhow::Context;
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::pybacked::PyBackedBytes;
use pyo3::types::{PyBool, PyBytes, PyDict, PyList, PyString, PyTuple};

use springride::app::analysis::{analyze_events, input_label};
use springride::app::settings::{with_overrides, AnalysisOverrides, OverrideValue, OVERRIDE_KEYS};
use springride::config::{AnalysisConfig, Config};
use springride::evaluate::report::table::{ipc_stream, segments_batch};
use springride::evaluate::segment::read_segments_file;
use springride::recording::{inspect_file, read_events_from, read_events_from_seekable};
use springride::sources::replay::{open_file, EventIter, ReplayOptions};

create_exception!(
    _native,
    SpringrideError,
    PyException,
    "An analysis or input error, with the CLI's message (it names the field, file or byte)."
);

fn err(e: anyhow::Error) -> PyErr {
    SpringrideError::new_err(format!("{e:#}"))
}

/// A keyword argument's value: `bool`, a number (`int`, `float`, anything with `__float__`),
/// `str`, `os.PathLike`, a list or tuple of these; anything else as its `str()`, which the CLI
/// would have been given.
fn override_value(v: &Bound<'_, PyAny>) -> PyResult<OverrideValue> {
    if let Ok(b) = v.cast::<PyBool>() {
        return Ok(OverrideValue::Bool(b.is_true()));
    }
    if let Ok(s) = v.cast::<PyString>() {
        return Ok(OverrideValue::Text(s.extract::<String>()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        return v
            .try_iter()?
            .map(|item| override_value(&item?))
            .collect::<PyResult<_>>()
            .map(OverrideValue::List);
    }
    if let Ok(x) = v.extract::<f64>() {
        return Ok(OverrideValue::Number(x));
    }
    if let Ok(p) = v.extract::<PathBuf>() {
        return Ok(OverrideValue::Text(p.to_string_lossy().into_owned()));
    }
    Ok(OverrideValue::Text(v.str()?.extract::<String>()?))
}

/// The keyword overrides (a dict, in call order; `None` values are not given), checked.
fn overrides_of(d: Option<&Bound<'_, PyDict>>) -> PyResult<AnalysisOverrides> {
    let mut values = Vec::new();
    for (k, v) in d.into_iter().flat_map(|d| d.iter()) {
        if !v.is_none() {
            values.push((k.extract::<String>()?, override_value(&v)?));
        }
    }
    AnalysisOverrides::from_values(values).map_err(|e| SpringrideError::new_err(e.to_string()))
}

/// The config: a TOML file, or the keys of `[analysis]` as JSON (from a dict), then the
/// overrides; validated once, as `analyze` validates it.
fn build_config(
    config_path: Option<PathBuf>,
    analysis_json: Option<String>,
    overrides: &AnalysisOverrides,
) -> anyhow::Result<Config> {
    let cfg = match (config_path, analysis_json) {
        (Some(p), _) => Config::load(&p)?,
        (None, Some(j)) => {
            let analysis: AnalysisConfig = serde_json::from_str(&j)
                .context("config dict (the keys of the [analysis] table)")?;
            Config {
                analysis,
                ..Config::default()
            }
        }
        (None, None) => Config::default(),
    };
    with_overrides(cfg, overrides).context("after applying the overrides")
}

/// A Python binary file-like object as a `Read`: each read takes the GIL for one `read(n)`.
struct PyReader(Py<PyAny>);

/// The `read(n)` size for a stream: the reader asks for whole chunk records (MiBs, read with
/// one call straight into its buffer) and for small records (the message indexes after every
/// chunk, read and dropped in reads of 16 KiB or less); a buffer this size turns those into
/// one Python call per MiB (each call takes the GIL and goes through the Python object, e.g.
/// botocore and urllib3).
const STREAM_READ_BYTES: usize = 1 << 20;

impl Read for PyReader {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        Python::attach(|py| {
            let data = self
                .0
                .bind(py)
                .call_method1("read", (buf.len(),))
                .map_err(io::Error::other)?;
            let bytes = data.cast::<PyBytes>().map_err(|_| {
                io::Error::new(
                    io::ErrorKind::InvalidData,
                    "read() of the file-like object did not return bytes",
                )
            })?;
            let b = bytes.as_bytes();
            if b.len() > buf.len() {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidData,
                    "read(n) of the file-like object returned more than n bytes",
                ));
            }
            buf[..b.len()].copy_from_slice(b);
            Ok(b.len())
        })
    }
}

/// Where the recording comes from.
enum Source {
    Path(PathBuf),
    Bytes(PyBackedBytes),
    Stream(Py<PyAny>),
}

fn source_of(obj: &Bound<'_, PyAny>) -> PyResult<Source> {
    if let Ok(b) = obj.extract::<PyBackedBytes>() {
        return Ok(Source::Bytes(b));
    }
    if obj.hasattr("read")? {
        return Ok(Source::Stream(obj.clone().unbind()));
    }
    match obj.extract::<PathBuf>() {
        Ok(p) => Ok(Source::Path(p)),
        Err(_) => Err(pyo3::exceptions::PyTypeError::new_err(
            "source must be a path, bytes, or a binary file-like object with read()",
        )),
    }
}

/// The events of a source; streams and bytes are MCAP (checked by its magic).
fn open_source(source: Source, name: &str, opts: &ReplayOptions) -> anyhow::Result<EventIter> {
    let path = PathBuf::from(name);
    Ok(match source {
        Source::Path(p) => open_file(&p, opts)?,
        Source::Bytes(b) => {
            let reader = read_events_from_seekable(Cursor::new(b), &path)?;
            EventIter::from_mcap(path, reader, opts)
        }
        Source::Stream(obj) => {
            let reader = read_events_from(
                BufReader::with_capacity(STREAM_READ_BYTES, PyReader(obj)),
                &path,
            )?;
            EventIter::from_mcap(path, reader, opts)
        }
    })
}

/// Analyse one recording; returns the long table as an Arrow IPC stream, the label used, the
/// sample rate and the MCAP metadata records.
#[pyfunction]
#[pyo3(signature = (source, config_path=None, analysis_json=None, overrides=None, label=None, segments=None))]
#[allow(clippy::type_complexity)]
fn analyze(
    py: Python<'_>,
    source: &Bound<'_, PyAny>,
    config_path: Option<PathBuf>,
    analysis_json: Option<String>,
    overrides: Option<&Bound<'_, PyDict>>,
    label: Option<String>,
    segments: Option<PathBuf>,
) -> PyResult<(
    Py<PyBytes>,
    String,
    f64,
    Vec<(String, std::collections::BTreeMap<String, String>)>,
)> {
    let src = source_of(source)?;
    let overrides = overrides_of(overrides)?;
    let label = match (&label, &src) {
        (Some(l), _) => l.clone(),
        (None, Source::Path(p)) => input_label(p),
        (None, _) => "input".to_string(),
    };
    let name = match &src {
        Source::Path(p) => p.display().to_string(),
        _ => format!("<{label}>"),
    };
    let result = py.detach(move || -> anyhow::Result<_> {
        let cfg = build_config(config_path, analysis_json, &overrides)?;
        let specs = match segments.as_ref().or(cfg.analysis.segments_file.as_ref()) {
            Some(p) => Some(read_segments_file(p)?),
            None => None,
        };
        let opts = overrides.replay_options(&cfg);
        let events = open_source(src, &name, &opts)?;
        let a = analyze_events(&cfg, specs, &label, events, overrides.force_sample_rate)?;
        let ipc = ipc_stream(&segments_batch(&a.segments)?)?;
        Ok((ipc, label, a.sample_rate_hz, a.metadata))
    });
    let (ipc, label, fs, metadata) = result.map_err(err)?;
    Ok((PyBytes::new(py, &ipc).unbind(), label, fs, metadata))
}

/// The effective `[analysis]` settings (config, then overrides) as TOML text: what a run with
/// them computes (the fleet pipeline hashes it into the design id).
#[pyfunction]
#[pyo3(signature = (config_path=None, analysis_json=None, overrides=None))]
fn settings(
    py: Python<'_>,
    config_path: Option<PathBuf>,
    analysis_json: Option<String>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<String> {
    let overrides = overrides_of(overrides)?;
    py.detach(move || {
        let cfg = build_config(config_path, analysis_json, &overrides)?;
        toml::to_string(&cfg.analysis).context("serialising the settings")
    })
    .map_err(err)
}

/// `springride inspect --json` of one MCAP file, as JSON text.
#[pyfunction]
fn inspect(py: Python<'_>, path: PathBuf) -> PyResult<String> {
    py.detach(move || -> anyhow::Result<String> {
        let r = inspect_file(Path::new(&path))
            .with_context(|| format!("inspecting {}", path.display()))?;
        Ok(serde_json::to_string(&r)?)
    })
    .map_err(err)
}

/// The keyword overrides: `(key, CLI flag as its errors name it, is a switch)`, in the CLI's
/// order.
#[pyfunction]
fn override_keys() -> Vec<(&'static str, &'static str, bool)> {
    OVERRIDE_KEYS
        .iter()
        .map(|k| (k.key, k.flag, k.switch))
        .collect()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", springride::VERSION)?;
    m.add("SpringrideError", m.py().get_type::<SpringrideError>())?;
    m.add_function(wrap_pyfunction!(analyze, m)?)?;
    m.add_function(wrap_pyfunction!(settings, m)?)?;
    m.add_function(wrap_pyfunction!(inspect, m)?)?;
    m.add_function(wrap_pyfunction!(override_keys, m)?)?;
    Ok(())
}
