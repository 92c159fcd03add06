//! `stlc._native`: the Python package's native module, a thin front end over the `stlc`
//! library (like the CLI, and sharing its code paths: `stlc::compile`, `plan::Request`,
//! `plan::solve`, `plan::file::plan_file`, `traj::parse`/`traj::from_arrays`), so that the
//! numbers Python gets are the CLI's, bit for bit.
//!
//! numpy arrays cross as one contiguous `float64` buffer each (no Python object per sample),
//! and the GIL is released while a tape is evaluated or a plan is made.

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList, PyString};
use std::ops::ControlFlow;
use std::sync::OnceLock;
use std::time::{Duration, Instant};
use stlc::diag::RenderStyle;
use stlc::ir::{Evaluator, Signals, Smoothing, Tape};
use stlc::plan;
use stlc::sema::{AgentId, Axis, Signal};
use stlc::traj::PlanFile;

pyo3::create_exception!(
    stlc,
    Error,
    PyValueError,
    "Base class of stlc's errors (a ValueError): bad mission text, a bad trajectory, a plan \
     that cannot be made."
);
pyo3::create_exception!(
    stlc,
    CompileError,
    Error,
    "The mission source was rejected. `.diagnostics` lists every problem (code, severity, \
     message, line, column, help); `str()` is the CLI's rendering."
);
pyo3::create_exception!(
    stlc,
    TrajectoryError,
    Error,
    "A trajectory cannot be evaluated for the mission (wrong agents, too few samples, NaN, a \
     signal the mission reads is missing). `.diagnostics` lists every problem."
);
pyo3::create_exception!(
    stlc,
    PlanError,
    Error,
    "A plan cannot be made: a setting out of range, an infeasible start, starts of the wrong \
     shape. The message names the setting as its keyword."
);

/// One problem found in a mission, a trajectory or a plan request.
#[pyclass(frozen, module = "stlc")]
#[derive(Clone)]
struct Diagnostic {
    /// The stable code, e.g. `stlc::unknown-name`.
    #[pyo3(get)]
    code: String,
    /// `"error"` or `"warning"`.
    #[pyo3(get)]
    severity: String,
    /// The headline.
    #[pyo3(get)]
    message: String,
    /// Line of the offending text (from 1), or None when the problem has no place.
    #[pyo3(get)]
    line: Option<usize>,
    /// Column (from 1, in characters), or None.
    #[pyo3(get)]
    column: Option<usize>,
    /// What is said at the offending text, if anything.
    #[pyo3(get)]
    label: Option<String>,
    /// How to fix it, where the fix is clear.
    #[pyo3(get)]
    help: Option<String>,
    /// Further facts.
    #[pyo3(get)]
    notes: Vec<String>,
    rendered: String,
}

#[pymethods]
impl Diagnostic {
    fn __repr__(&self) -> String {
        let at = match (self.line, self.column) {
            (Some(l), Some(c)) => format!(", line={l}, column={c}"),
            _ => String::new(),
        };
        format!(
            "Diagnostic(code={}, severity={}{at}, message={})",
            str_repr(&self.code),
            str_repr(&self.severity),
            str_repr(&self.message)
        )
    }

    fn __str__(&self) -> String {
        self.rendered.clone()
    }
}

fn diagnostic(d: &stlc::diag::Diagnostic, name: &str, src: &str) -> Diagnostic {
    let at = d
        .primary
        .as_ref()
        .map(|l| stlc::diag::line_column(src, l.span.start));
    Diagnostic {
        code: d.code.as_str().to_string(),
        severity: if d.is_error() { "error" } else { "warning" }.to_string(),
        message: d.message.clone(),
        line: at.map(|a| a.0),
        column: at.map(|a| a.1),
        label: d
            .primary
            .as_ref()
            .map(|l| l.message.clone())
            .filter(|m| !m.is_empty()),
        help: d.help.clone(),
        notes: d.notes.clone(),
        rendered: stlc::diag::render(std::slice::from_ref(d), name, src, RenderStyle::plain())
            .trim_end()
            .to_string(),
    }
}

/// The CLI's rendering of `diags` against `src` (what `stlc check --color never` prints on
/// stderr), summary line included.
fn rendering(diags: &[stlc::diag::Diagnostic], name: &str, src: &str) -> String {
    let mut text = stlc::diag::render(diags, name, src, RenderStyle::plain());
    if let Some(line) = stlc::diag::summary(diags, name) {
        text.push_str(&line);
    }
    text
}

/// An exception of type `E` with `message` and a `.diagnostics` list.
fn raise<E: pyo3::PyTypeInfo>(py: Python<'_>, message: String, diags: Vec<Diagnostic>) -> PyErr {
    let err = PyErr::new::<E, _>(message);
    let list = PyList::new(py, diags).and_then(|l| err.value(py).setattr("diagnostics", l));
    match list {
        Ok(()) => err,
        Err(e) => e,
    }
}

fn plan_error(py: Python<'_>, e: &plan::PlanError) -> PyErr {
    let d = e.diagnostic();
    raise::<PlanError>(py, e.to_string(), vec![diagnostic(&d, "", "")])
}

/// Compiles mission source text into a Mission.
///
/// Arguments:
///     source: the mission text (the language of docs/language.md).
///     agents: the size of the file's one fleet (what `stlc ... --agents N` sets).
///     path: the name shown in diagnostics.
///
/// Raises:
///     CompileError: the text is rejected; `.diagnostics` lists every problem and `str()`
///         is what `stlc check` prints. Warnings do not raise: see `Mission.warnings`.
#[pyfunction]
#[pyo3(signature = (source, *, agents = None, path = "<string>"))]
fn compile(py: Python<'_>, source: &str, agents: Option<i64>, path: &str) -> PyResult<Mission> {
    let agents = match agents {
        None => None,
        Some(n) if n >= 1 && n as u64 <= stlc::sema::MAX_FLEET as u64 => Some(n as usize),
        Some(n) => {
            return Err(PyValueError::new_err(format!(
                "`agents` must be a whole number from 1 to {}, found {n}",
                stlc::sema::MAX_FLEET
            )));
        }
    };
    let source = source.to_string();
    let path = path.to_string();
    let (out, lse) = py.detach(|| {
        let out = stlc::compile(&source, &stlc::sema::Options { agents });
        let lse = out
            .mission
            .as_ref()
            .map(|m| stlc::ir::lower(m, Smoothing::Lse));
        (out, lse)
    });
    let diags: Vec<Diagnostic> = out
        .diagnostics
        .iter()
        .map(|d| diagnostic(d, &path, &source))
        .collect();
    match (out.mission, lse) {
        (Some(mission), Some(Ok(lse))) => Ok(Mission {
            mission,
            source,
            path,
            warnings: diags,
            lse,
            under: OnceLock::new(),
        }),
        (Some(m), Some(Err(e))) => {
            let d = e.diagnostic(&m);
            let text = rendering(std::slice::from_ref(&d), &path, &source);
            Err(raise::<CompileError>(
                py,
                text,
                vec![diagnostic(&d, &path, &source)],
            ))
        }
        _ => {
            let text = rendering(&out.diagnostics, &path, &source);
            Err(raise::<CompileError>(py, text, diags))
        }
    }
}

/// Reads and compiles a mission file (see `compile`); `path` is the name in diagnostics.
///
/// Raises:
///     OSError (FileNotFoundError, ...): the file cannot be read.
///     Error: it is not UTF-8.
///     CompileError: it is rejected.
#[pyfunction]
#[pyo3(signature = (path, *, agents = None))]
fn load(py: Python<'_>, path: std::path::PathBuf, agents: Option<i64>) -> PyResult<Mission> {
    let bytes = std::fs::read(&path)?;
    let name = path.to_string_lossy().to_string();
    let source = String::from_utf8(bytes).map_err(|e| {
        Error::new_err(format!(
            "`{name}` is not valid UTF-8 (first bad byte at offset {})",
            e.utf8_error().valid_up_to()
        ))
    })?;
    compile(py, &source, agents, &name)
}

/// A checked mission, ready to evaluate trajectories and plan.
#[pyclass(frozen, module = "stlc")]
struct Mission {
    mission: stlc::sema::Mission,
    source: String,
    path: String,
    warnings: Vec<Diagnostic>,
    lse: Tape,
    under: OnceLock<Result<Tape, String>>,
}

fn smoothing_of(name: &str) -> PyResult<Smoothing> {
    match name {
        "lse" => Ok(Smoothing::Lse),
        "under" => Ok(Smoothing::Under),
        other => Err(PyValueError::new_err(format!(
            "`smoothing` must be \"lse\" or \"under\", found {other:?}"
        ))),
    }
}

/// A contiguous float64 array of `x` (any array-like of real numbers: bool, int, uint or
/// float; complex, strings and objects are refused rather than cast), with its shape.
fn float_array<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<(Vec<usize>, PyReadonlyArrayDyn<'py, f64>)> {
    let np = py.import("numpy")?;
    let raw = np.call_method1("asarray", (x,))?;
    let dtype = raw.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "b" | "i" | "u" | "f") {
        return Err(PyTypeError::new_err(format!(
            "`{name}` must hold real numbers, found an array of dtype {}",
            dtype.str()?
        )));
    }
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", "float64")?;
    let arr = np.call_method("ascontiguousarray", (raw,), Some(&kwargs))?;
    let arr: PyReadonlyArrayDyn<'py, f64> = arr.extract()?;
    let shape = arr.shape().to_vec();
    Ok((shape, arr))
}

fn shape_text(shape: &[usize]) -> String {
    let parts: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    if parts.len() == 1 {
        format!("({},)", parts[0])
    } else {
        format!("({})", parts.join(", "))
    }
}

/// Positions, velocities and accelerations, each an array if given.
type SignalArrays<'py> = Vec<Option<PyReadonlyArrayDyn<'py, f64>>>;

/// `(agents, samples, 3)` arrays, as one value per signal.
fn signal_arrays<'py>(
    py: Python<'py>,
    p: &Bound<'py, PyAny>,
    v: Option<&Bound<'py, PyAny>>,
    a: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Vec<usize>, SignalArrays<'py>)> {
    if p.is_none() {
        return Err(PyTypeError::new_err(
            "a trajectory is needed: positions of shape (agents, samples, 3), a trajectory \
             dict, JSON text or a Plan",
        ));
    }
    let mut shape0: Option<Vec<usize>> = None;
    let mut out = Vec::new();
    for (name, x) in [
        ("positions", Some(p)),
        ("velocities", v),
        ("accelerations", a),
    ] {
        let Some(x) = x.filter(|x| !x.is_none()) else {
            out.push(None);
            continue;
        };
        let (shape, arr) = float_array(py, x, name)?;
        if shape.len() != 3 || shape[2] != 3 {
            return Err(PyValueError::new_err(format!(
                "`{name}` must have shape (agents, samples, 3), found {}",
                shape_text(&shape)
            )));
        }
        match &shape0 {
            None => shape0 = Some(shape),
            Some(s0) if *s0 != shape => {
                return Err(PyValueError::new_err(format!(
                    "`{name}` has shape {} but `positions` has {}",
                    shape_text(&shape),
                    shape_text(s0)
                )));
            }
            _ => {}
        }
        out.push(Some(arr));
    }
    Ok((shape0.unwrap_or_default(), out))
}

impl Mission {
    /// What `eval` computes once the trajectory is converted: both passes, the error bound
    /// and the lowest terms.
    fn robustness_of(&self, tape: &Tape, sig: &Signals, k: f64) -> Robustness {
        let mut ev = Evaluator::new(tape);
        let smooth = ev.smooth(sig, k);
        let exact = ev.exact(sig);
        let (down, up) = tape.error_bound(k);
        let lowest: Vec<Conjunct> =
            stlc::ir::eval::lowest_conjuncts(&ev, stlc::plan::file::LOWEST_TERMS)
                .iter()
                .map(|l| Conjunct {
                    text: l.conjunct.text.clone(),
                    value: l.value,
                    time: l.sample as f64 * tape.dt(),
                    sample: l.sample,
                    agents: l
                        .agents
                        .iter()
                        .map(|a| tape.agent_names()[a.0].clone())
                        .collect(),
                })
                .collect();
        Robustness {
            robustness: exact,
            smooth_robustness: smooth,
            delta: down.max(up),
            satisfied: stlc::ir::satisfies(exact),
            k,
            lowest: lowest.first().cloned(),
            lowest_conjuncts: lowest,
        }
    }

    fn tape(&self, smoothing: &str) -> PyResult<&Tape> {
        match smoothing_of(smoothing)? {
            Smoothing::Lse => Ok(&self.lse),
            Smoothing::Under => self
                .under
                .get_or_init(|| {
                    stlc::ir::lower(&self.mission, Smoothing::Under)
                        .map_err(|e| e.diagnostic(&self.mission).message)
                })
                .as_ref()
                .map_err(|e| Error::new_err(e.clone())),
        }
    }

    fn k_of(&self, k: Option<f64>) -> PyResult<f64> {
        let k = k.or(self.mission.planner.k).unwrap_or(stlc::ir::DEFAULT_K);
        if k.is_finite() && k > 0.0 {
            Ok(k)
        } else {
            Err(PyValueError::new_err(format!(
                "`k` must be a positive number, found {k}"
            )))
        }
    }

    fn trajectory_error(
        &self,
        py: Python<'_>,
        errors: &[stlc::traj::TrajError],
        text: Option<&str>,
    ) -> PyErr {
        let name = "<trajectory>";
        let diags: Vec<stlc::diag::Diagnostic> = errors
            .iter()
            .map(|e| match text {
                Some(t) => e.diagnostic(t),
                None => stlc::diag::Diagnostic::unplaced(e.code, e.message.clone()),
            })
            .collect();
        let src = text.unwrap_or("");
        let message = if text.is_some() {
            rendering(&diags, name, src)
        } else {
            let lines: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
            lines.join("\n")
        };
        raise::<TrajectoryError>(
            py,
            message,
            diags.iter().map(|d| diagnostic(d, name, src)).collect(),
        )
    }

    /// The signals of a trajectory given as a dict like the JSON file, JSON text, a Plan, or
    /// arrays; and the number of samples it gave (for JSON only when `count`, since that
    /// reads the text once more; else 0).
    fn signals(
        &self,
        py: Python<'_>,
        trajectory: &Bound<'_, PyAny>,
        velocities: Option<&Bound<'_, PyAny>>,
        accelerations: Option<&Bound<'_, PyAny>>,
        tape: &Tape,
        count: bool,
    ) -> PyResult<(Signals, usize)> {
        let json_text: Option<String> = if let Ok(s) = trajectory.cast::<PyString>() {
            Some(s.extract::<String>()?)
        } else if let Ok(p) = trajectory.cast::<Plan>() {
            Some(serde_json::to_string(&p.get().doc).map_err(|e| Error::new_err(e.to_string()))?)
        } else if let Ok(d) = trajectory.cast::<PyDict>() {
            if let Some(p) = d.get_item("positions")? {
                let v = d.get_item("velocities")?;
                let a = d.get_item("accelerations")?;
                return self.signals(py, &p, v.as_ref(), a.as_ref(), tape, count);
            }
            let tolist = py.eval(c"lambda o: o.tolist()", None, None)?;
            let kwargs = PyDict::new(py);
            kwargs.set_item("default", tolist)?;
            let text = py
                .import("json")?
                .call_method("dumps", (d,), Some(&kwargs))?;
            Some(text.extract::<String>()?)
        } else {
            None
        };
        if let Some(text) = json_text {
            if velocities.is_some_and(|v| !v.is_none())
                || accelerations.is_some_and(|a| !a.is_none())
            {
                return Err(PyTypeError::new_err(
                    "`velocities` and `accelerations` go with a positions array, not with a \
                     trajectory dict, JSON text or Plan",
                ));
            }
            return match stlc::traj::parse(&text, &self.mission, tape) {
                Ok(sig) => {
                    let samples = if count {
                        PlanFile::parse(&text).map_or(0, |f| f.samples())
                    } else {
                        0
                    };
                    Ok((sig, samples))
                }
                Err(errors) => Err(self.trajectory_error(py, &errors, Some(&text))),
            };
        }
        let (shape, arrays) = signal_arrays(py, trajectory, velocities, accelerations)?;
        let slices: Vec<Option<&[f64]>> = arrays
            .iter()
            .map(|a| a.as_ref().map(|a| a.as_slice()).transpose())
            .collect::<Result<_, _>>()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let x = stlc::traj::Arrays {
            agents: shape[0],
            samples: shape[1],
            p: slices[0].unwrap_or(&[]),
            v: slices[1],
            a: slices[2],
        };
        match stlc::traj::from_arrays(&x, &self.mission, tape) {
            Ok(sig) => Ok((sig, shape[1])),
            Err(errors) => Err(self.trajectory_error(py, &errors, None)),
        }
    }
}

/// A conjunct of the mission's top level, at its lowest.
#[pyclass(frozen, module = "stlc", get_all)]
#[derive(Clone)]
struct Conjunct {
    /// The checked formula, printed.
    text: String,
    /// Its exact robustness.
    value: f64,
    /// The time at which that value is attained, s.
    time: f64,
    /// The sample at which it is attained.
    sample: usize,
    /// The agents it reads.
    agents: Vec<String>,
}

#[pymethods]
impl Conjunct {
    fn __repr__(&self) -> String {
        format!(
            "Conjunct({}, value={}, time={})",
            str_repr(&self.text),
            float_repr(self.value),
            float_repr(self.time)
        )
    }
}

/// A string as Python's `repr` writes it (single quotes).
fn str_repr(s: &str) -> String {
    let mut out = String::from("'");
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '\'' => out.push_str("\\'"),
            '\n' => out.push_str("\\n"),
            c => out.push(c),
        }
    }
    out.push('\'');
    out
}

fn float_repr(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{x:?}")
    }
}

/// The robustness of a trajectory.
#[pyclass(frozen, module = "stlc", get_all)]
struct Robustness {
    /// Exact robustness (the Boolean semantics' margin: > 0 satisfies).
    robustness: f64,
    /// Smooth robustness at `k`.
    smooth_robustness: f64,
    /// The bound on |smooth - exact| at `k`.
    delta: f64,
    /// Whether the trajectory satisfies the mission (robustness > 0).
    satisfied: bool,
    /// The smoothing constant used.
    k: f64,
    /// The lowest conjunct of the mission's top level, with its time (None for `true`).
    lowest: Option<Conjunct>,
    /// The lowest few conjuncts (up to 5), lowest first.
    lowest_conjuncts: Vec<Conjunct>,
}

#[pymethods]
impl Robustness {
    fn __repr__(&self) -> String {
        format!(
            "Robustness(robustness={}, smooth_robustness={}, delta={}, satisfied={})",
            float_repr(self.robustness),
            float_repr(self.smooth_robustness),
            float_repr(self.delta),
            if self.satisfied { "True" } else { "False" }
        )
    }
}

/// The smooth robustness and its gradient with respect to every sample.
#[pyclass(frozen, module = "stlc")]
struct Gradient {
    /// The smooth robustness at `k`.
    #[pyo3(get)]
    smooth_robustness: f64,
    /// The smoothing constant used.
    #[pyo3(get)]
    k: f64,
    positions: Py<PyAny>,
    velocities: Py<PyAny>,
    accelerations: Py<PyAny>,
}

#[pymethods]
impl Gradient {
    /// d smooth / d positions, shape (agents, samples, 3).
    #[getter]
    fn positions(&self, py: Python<'_>) -> Py<PyAny> {
        self.positions.clone_ref(py)
    }
    /// d smooth / d velocities, shape (agents, samples, 3).
    #[getter]
    fn velocities(&self, py: Python<'_>) -> Py<PyAny> {
        self.velocities.clone_ref(py)
    }
    /// d smooth / d accelerations, shape (agents, samples, 3).
    #[getter]
    fn accelerations(&self, py: Python<'_>) -> Py<PyAny> {
        self.accelerations.clone_ref(py)
    }
    fn __repr__(&self) -> String {
        format!(
            "Gradient(smooth_robustness={}, k={})",
            float_repr(self.smooth_robustness),
            float_repr(self.k)
        )
    }
}

/// One signal of `sig` as an `(agents, samples, 3)` array (zeros past the tape's samples).
fn signal_array<'py>(
    py: Python<'py>,
    sig: &Signals,
    signal: Signal,
    samples: usize,
) -> PyResult<Py<PyAny>> {
    let mut arr = Array3::<f64>::zeros((sig.agents, samples, 3));
    for a in 0..sig.agents {
        for ax in Axis::ALL {
            let c = sig.component(AgentId(a), signal, ax);
            for (k, x) in c.iter().enumerate().take(samples) {
                arr[[a, k, ax as usize]] = *x;
            }
        }
    }
    Ok(arr.into_pyarray(py).into_any().unbind())
}

const SETTINGS: &[&str] = &[
    "max_iter",
    "patience",
    "threshold",
    "alpha",
    "restarts",
    "improve",
    "finish",
    "k_steps",
    "polish",
    "central",
    "budget",
    "projection",
    "gamma",
    "k",
    "smoothing",
    "groups",
    "block",
    "time_budget",
];

#[pymethods]
impl Mission {
    /// The agents' names, in the mission's order (fleets expanded: `uav[1]`, ...).
    #[getter]
    fn agents(&self) -> Vec<String> {
        self.mission.agents.iter().map(|a| a.name.clone()).collect()
    }
    /// The horizon, s.
    #[getter]
    fn horizon(&self) -> f64 {
        self.mission.horizon
    }
    /// Spline segments N.
    #[getter]
    fn segments(&self) -> usize {
        self.mission.segments
    }
    /// Samples per signal (N * tau / dt + 1).
    #[getter]
    fn samples(&self) -> usize {
        self.mission.samples
    }
    /// Sampling time, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.mission.planner.dt
    }
    /// Spline segment length, s.
    #[getter]
    fn tau(&self) -> f64 {
        self.mission.planner.tau
    }
    /// The smoothing constant used by default (the file's `k`, else 50).
    #[getter]
    fn k(&self) -> f64 {
        self.mission.planner.k.unwrap_or(stlc::ir::DEFAULT_K)
    }
    /// The file's seed, if it sets one.
    #[getter]
    fn seed(&self) -> Option<u64> {
        self.mission.planner.seed
    }
    /// The workspace box `(lo, hi)`, if the mission sets one.
    #[getter]
    fn workspace(&self) -> Option<([f64; 3], [f64; 3])> {
        self.mission
            .planner
            .workspace
            .map(|(lo, hi)| ([lo[0], lo[1], lo[2]], [hi[0], hi[1], hi[2]]))
    }
    /// The regions: dicts with `name` (None for inline ones), `shape` ("box" or "ball") and
    /// `lo`/`hi` or `center`/`radius`.
    #[getter]
    fn regions<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let v3 = |v: &nalgebra::Vector3<f64>| [v[0], v[1], v[2]];
        self.mission
            .regions
            .iter()
            .map(|r| {
                let d = PyDict::new(py);
                d.set_item("name", r.name.clone())?;
                match &r.shape {
                    stlc::sema::Shape::Box { lo, hi } => {
                        d.set_item("shape", "box")?;
                        d.set_item("lo", v3(lo))?;
                        d.set_item("hi", v3(hi))?;
                    }
                    stlc::sema::Shape::Ball { center, radius } => {
                        d.set_item("shape", "ball")?;
                        d.set_item("center", v3(center))?;
                        d.set_item("radius", *radius)?;
                    }
                }
                Ok(d)
            })
            .collect()
    }
    /// The warnings the compiler gave (a list of Diagnostic).
    #[getter]
    fn warnings(&self) -> Vec<Diagnostic> {
        self.warnings.clone()
    }
    /// The source text.
    #[getter]
    fn source(&self) -> &str {
        &self.source
    }
    /// The path given to `load` (or `compile`'s `path`).
    #[getter]
    fn path(&self) -> &str {
        &self.path
    }

    fn __repr__(&self) -> String {
        format!(
            "Mission({}, agents={}, horizon={}, segments={}, samples={})",
            str_repr(&self.path),
            self.mission.agents.len(),
            float_repr(self.mission.horizon),
            self.mission.segments,
            self.mission.samples
        )
    }

    /// The tape the mission lowers to, one instruction per line (what `stlc dump-ir` prints).
    #[pyo3(signature = (*, k = None, smoothing = "lse"))]
    fn dump_ir(&self, k: Option<f64>, smoothing: &str) -> PyResult<String> {
        let tape = self.tape(smoothing)?;
        Ok(stlc::ir::print::dump(tape, &self.source, self.k_of(k)?))
    }

    /// The exact and smooth robustness of a trajectory: `stlc eval` from Python.
    ///
    /// Arguments:
    ///     trajectory: positions as an array-like of shape (agents, samples, 3) sampled
    ///         every `dt` from t = 0 (then `velocities` and `accelerations`, same shape, are
    ///         needed only if the mission reads them); or a dict like the trajectory JSON
    ///         file (`{"dt": .., "agents": [{"name", "p", "v", "a"}]}`), or a dict with
    ///         `positions` (and `velocities`, `accelerations`) arrays, or JSON text, or a
    ///         Plan. Samples past the horizon are ignored.
    ///     k: the smoothing constant (default: the file's `k`, else 50).
    ///     smoothing: "lse" or "under".
    ///
    /// Returns:
    ///     Robustness: `robustness`, `smooth_robustness`, `delta`, `satisfied`, `lowest`.
    ///
    /// Raises:
    ///     TrajectoryError: wrong agents, too few samples, NaN or inf, a missing signal.
    ///     ValueError: an array of the wrong shape.
    #[pyo3(signature = (trajectory, velocities = None, accelerations = None, *, k = None, smoothing = "lse"))]
    fn eval(
        &self,
        py: Python<'_>,
        trajectory: &Bound<'_, PyAny>,
        velocities: Option<&Bound<'_, PyAny>>,
        accelerations: Option<&Bound<'_, PyAny>>,
        k: Option<f64>,
        smoothing: &str,
    ) -> PyResult<Robustness> {
        let tape = self.tape(smoothing)?;
        let k = self.k_of(k)?;
        let (sig, _) = self.signals(py, trajectory, velocities, accelerations, tape, false)?;
        Ok(py.detach(|| self.robustness_of(tape, &sig, k)))
    }

    /// For benchmarks: seconds per evaluation inside the library (what `eval` computes, from
    /// signals already converted), the best of `repeats` runs.
    #[pyo3(signature = (trajectory, velocities = None, accelerations = None, *, repeats = 5))]
    fn _library_eval_seconds(
        &self,
        py: Python<'_>,
        trajectory: &Bound<'_, PyAny>,
        velocities: Option<&Bound<'_, PyAny>>,
        accelerations: Option<&Bound<'_, PyAny>>,
        repeats: usize,
    ) -> PyResult<f64> {
        let tape = &self.lse;
        let k = self.k_of(None)?;
        let (sig, _) = self.signals(py, trajectory, velocities, accelerations, tape, false)?;
        Ok(py.detach(|| {
            let mut best = f64::INFINITY;
            for _ in 0..repeats.max(1) {
                let t0 = Instant::now();
                std::hint::black_box(self.robustness_of(tape, &sig, k));
                best = best.min(t0.elapsed().as_secs_f64());
            }
            best
        }))
    }

    /// The smooth robustness of a trajectory and its gradient with respect to every sample
    /// of every signal (the adjoint pass the planner uses).
    ///
    /// Takes the trajectory as `eval` does. Returns a Gradient whose `positions`,
    /// `velocities` and `accelerations` are float64 arrays of shape (agents, samples, 3),
    /// `samples` being the trajectory's (zero past the horizon).
    #[pyo3(signature = (trajectory, velocities = None, accelerations = None, *, k = None, smoothing = "lse"))]
    fn gradient(
        &self,
        py: Python<'_>,
        trajectory: &Bound<'_, PyAny>,
        velocities: Option<&Bound<'_, PyAny>>,
        accelerations: Option<&Bound<'_, PyAny>>,
        k: Option<f64>,
        smoothing: &str,
    ) -> PyResult<Gradient> {
        let tape = self.tape(smoothing)?;
        let k = self.k_of(k)?;
        let (sig, samples) = self.signals(py, trajectory, velocities, accelerations, tape, true)?;
        let (smooth, grad) = py.detach(|| {
            let mut ev = Evaluator::new(tape);
            let mut grad = Signals::zeros(sig.agents, sig.samples);
            let smooth = ev.gradient(&sig, k, &mut grad);
            (smooth, grad)
        });
        let samples = samples.max(grad.samples);
        Ok(Gradient {
            smooth_robustness: smooth,
            k,
            positions: signal_array(py, &grad, Signal::Pos, samples)?,
            velocities: signal_array(py, &grad, Signal::Vel, samples)?,
            accelerations: signal_array(py, &grad, Signal::Acc, samples)?,
        })
    }

    /// Plans trajectories that maximise the mission's robustness: `stlc plan` from Python.
    ///
    /// Same settings, same defaults and, for a seed, the same plan bit for bit as the CLI
    /// (the timings aside). The GIL is released while planning; Ctrl-C raises
    /// KeyboardInterrupt.
    ///
    /// Arguments (all keyword-only):
    ///     seed: seed of the random starts and of the restarts (default: the file's `seed`,
    ///         else 1).
    ///     solver: "fbdl" (Algorithm 1, distributed; the default) or "centralized" (SQP over
    ///         every agent's waypoints at once).
    ///     starts: starts to use instead of the file's, array-like of shape (agents, 3) in
    ///         the mission's agent order.
    ///     threads: threads for the agents of a group, the evaluation and the finishing
    ///         phase (default: all cores); the plan does not depend on it.
    ///     progress: a callable `progress(iteration, best_robustness)` called after every
    ///         iterate; returning False stops planning and returns the best plan so far
    ///         (`plan.stop == "Interrupted"`, `plan.complete == False`); an exception it
    ///         raises propagates.
    ///     max_iter: iteration limit of one run (default 2000; 500 for
    ///         central="sqp").
    ///     patience, threshold: FBDL stops a run when the best exact robustness has not
    ///         grown by more than `threshold` m (default 1e-4) in `patience` iterations
    ///         (default 150).
    ///     alpha: FBDL's proximal weight (default 0.01); smaller takes bolder steps.
    ///     restarts: multi-start: runs from random feasible points after an
    ///         unsatisfied run, both solvers (default 20; 0 is the paper's Algorithm 1
    ///         alone).
    ///     improve: improvement restarts, both solvers: runs from random feasible points
    ///         once the mission is satisfied, keeping the plan with the largest exact
    ///         robustness (default 4; 0 stops at the first satisfying run).
    ///     finish: sweeps of the finishing phase, both solvers: trust-region steps that
    ///         raise the plan's exact robustness directly, each agent in turn for FBDL, all
    ///         jointly for the centralized solver (default 30; 0 turns it off).
    ///     k_steps: FBDL continuation on k (x 4 per step) after an unsatisfied run
    ///         (default 1).
    ///     polish: when the centralized solver polishes FBDL's plan: "unsatisfied" (the
    ///         default), "always" (or True), "never" (or False).
    ///     central: the centralized solver's algorithm, for solver="centralized" and the
    ///         polish: "spg" (spectral projected gradient, the default) or "sqp" (SQP with
    ///         an L-BFGS matrix, as Fly-by-Logic with IPOPT; slower).
    ///     budget: FBDL iterations of all runs together (default 10000).
    ///     projection: how FBDL's projections are solved: "active-set" (the default) or
    ///         "clarabel".
    ///     gamma: a constant step size in (0, 1] instead of the paper's 0.99^r + 0.001.
    ///     k: the smoothing constant (default: the file's `k`, else 50).
    ///     smoothing: "lse" (log-sum-exp, the default) or "under" (never above the exact
    ///         robustness).
    ///     groups: FBDL agent groups visited cyclically (default: the two halves of a
    ///         fleet, else one group per agent).
    ///     block: consecutive iterations per group (default 1).
    ///     time_budget: anytime planning: seconds to spend improving the plan; the best
    ///         plan found is returned (`plan.stop == "TimeBudget"`). Until the time is up
    ///         either solver goes on with its restarts (FBDL with continuation too) even
    ///         once the mission is satisfied. The plan then depends on the machine's speed.
    ///
    /// Returns:
    ///     Plan: the best plan found, satisfied or not (check `plan.satisfied`).
    ///
    /// Raises:
    ///     PlanError: a setting out of range (the message names it), starts of the wrong
    ///         shape, an infeasible start. TypeError: an unknown setting or a wrong type.
    #[pyo3(signature = (*, seed = None, solver = "fbdl", starts = None, threads = None, progress = None, **settings))]
    #[allow(clippy::too_many_arguments)]
    fn plan(
        &self,
        py: Python<'_>,
        seed: Option<u64>,
        solver: &str,
        starts: Option<&Bound<'_, PyAny>>,
        threads: Option<usize>,
        progress: Option<&Bound<'_, PyAny>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Plan> {
        let solver = match solver {
            "fbdl" => plan::Solver::Fbdl,
            "centralized" => plan::Solver::Centralized,
            other => {
                return Err(PlanError::new_err(format!(
                    "`solver` must be \"fbdl\" or \"centralized\", found {other:?}"
                )));
            }
        };
        let mut request = plan::Request {
            solver,
            seed,
            threads,
            ..plan::Request::default()
        };
        let mut smoothing = "lse".to_string();
        if let Some(settings) = settings {
            for (key, value) in settings.iter() {
                let key: String = key.extract()?;
                set(&mut request, &mut smoothing, &key, &value)?;
            }
        }
        let tape = self.tape(&smoothing)?;
        request.k = Some(self.k_of(request.k)?);
        let m = &self.mission;
        let method = request.method(m).map_err(|e| plan_error(py, &e))?;
        let seed = request.seed(m);
        let starts = match starts.filter(|s| !s.is_none()) {
            None => plan::starts::resolve(m, seed).map_err(|e| plan_error(py, &e))?,
            Some(s) => {
                let (shape, arr) = float_array(py, s, "starts")?;
                if shape.len() != 2 || shape[1] != 3 {
                    return Err(PlanError::new_err(format!(
                        "`starts` must have shape (agents, 3), found {}",
                        shape_text(&shape)
                    )));
                }
                let data = arr
                    .as_slice()
                    .map_err(|e| PyValueError::new_err(e.to_string()))?;
                data.chunks(3)
                    .map(|c| nalgebra::Vector3::new(c[0], c[1], c[2]))
                    .collect()
            }
        };
        let problem = plan::Problem::new(m, tape, starts).map_err(|e| plan_error(py, &e))?;
        let progress: Option<Py<PyAny>> = progress
            .filter(|p| !p.is_none())
            .map(|p| p.clone().unbind());
        let mut failure: Option<PyErr> = None;
        let result = py.detach(|| {
            let mut last_check = Instant::now();
            let mut on_progress = |pr: &plan::Progress| -> ControlFlow<()> {
                let now = Instant::now();
                let due = now.duration_since(last_check) >= Duration::from_millis(20);
                if progress.is_none() && !due {
                    return ControlFlow::Continue(());
                }
                let stop = Python::attach(|py| -> PyResult<bool> {
                    let mut stop = false;
                    if let Some(f) = &progress {
                        let out = f.call1(py, (pr.iter, pr.best))?;
                        stop = out.bind(py).is(PyBool::new(py, false).as_any());
                    }
                    if due {
                        py.check_signals()?;
                    }
                    Ok(stop)
                });
                if due {
                    last_check = now;
                }
                match stop {
                    Ok(false) => ControlFlow::Continue(()),
                    Ok(true) => ControlFlow::Break(()),
                    Err(e) => {
                        failure = Some(e);
                        ControlFlow::Break(())
                    }
                }
            };
            plan::solve(&problem, &method, &mut on_progress)
        });
        if let Some(e) = failure {
            return Err(e);
        }
        let result = result.map_err(|e| plan_error(py, &e))?;
        let mut doc = plan::file::plan_file(&self.path, seed, m, &problem, &method, &result);
        if result.stop == plan::StopReason::Interrupted {
            doc.complete = Some(false);
        }
        Ok(Plan { doc })
    }
}

/// Sets one keyword setting of `Mission.plan` on the request.
fn set(
    r: &mut plan::Request,
    smoothing: &mut String,
    key: &str,
    value: &Bound<'_, PyAny>,
) -> PyResult<()> {
    let count = |v: &Bound<'_, PyAny>| -> PyResult<usize> {
        if v.is_instance_of::<PyBool>() {
            return Err(PyTypeError::new_err(format!(
                "`{key}` must be a whole number, not a bool"
            )));
        }
        v.extract::<usize>().map_err(|_| {
            PyTypeError::new_err(format!(
                "`{key}` must be a whole number >= 0, found {}",
                v.repr().map_or("?".into(), |r| r.to_string())
            ))
        })
    };
    let real = |v: &Bound<'_, PyAny>| -> PyResult<f64> {
        v.extract::<f64>().map_err(|_| {
            PyTypeError::new_err(format!(
                "`{key}` must be a number, found {}",
                v.repr().map_or("?".into(), |r| r.to_string())
            ))
        })
    };
    let none = value.is_none();
    match key {
        "max_iter" => r.max_iter = if none { None } else { Some(count(value)?) },
        "patience" => r.patience = count(value)?,
        "threshold" => r.threshold = real(value)?,
        "alpha" => r.alpha = real(value)?,
        "restarts" => r.restarts = count(value)?,
        "improve" => r.improve = count(value)?,
        "finish" => r.finish = count(value)?,
        "k_steps" => r.k_steps = count(value)?,
        "budget" => r.budget = count(value)?,
        "gamma" => r.gamma = if none { None } else { Some(real(value)?) },
        "k" => r.k = if none { None } else { Some(real(value)?) },
        "groups" => r.groups = if none { None } else { Some(count(value)?) },
        "block" => r.block = count(value)?,
        "time_budget" => r.time_budget = if none { None } else { Some(real(value)?) },
        "polish" => {
            r.polish = if let Ok(b) = value.cast::<PyBool>() {
                if b.is_true() {
                    plan::Polish::Always
                } else {
                    plan::Polish::Never
                }
            } else {
                match value.extract::<String>().as_deref() {
                    Ok("never") => plan::Polish::Never,
                    Ok("unsatisfied") => plan::Polish::Unsatisfied,
                    Ok("always") => plan::Polish::Always,
                    _ => {
                        return Err(PlanError::new_err(
                            "`polish` must be \"never\", \"unsatisfied\", \"always\" or a bool",
                        ));
                    }
                }
            }
        }
        "central" => {
            r.central = match value.extract::<String>().as_deref() {
                Ok("spg") => plan::Algorithm::Spg,
                Ok("sqp") => plan::Algorithm::Sqp,
                _ => return Err(PlanError::new_err("`central` must be \"spg\" or \"sqp\"")),
            }
        }
        "projection" => {
            r.projector = match value.extract::<String>().as_deref() {
                Ok("active-set") => plan::qp::Projector::ActiveSet,
                Ok("clarabel") => plan::qp::Projector::Clarabel,
                _ => {
                    return Err(PlanError::new_err(
                        "`projection` must be \"active-set\" or \"clarabel\"",
                    ));
                }
            }
        }
        "smoothing" => {
            let s: String = value.extract()?;
            smoothing_of(&s)?;
            *smoothing = s;
        }
        other => {
            return Err(PyTypeError::new_err(format!(
                "plan() got an unexpected keyword argument {} (the settings are {}, \
                 besides seed, solver, starts, threads and progress)",
                str_repr(other),
                SETTINGS.join(", ")
            )));
        }
    }
    Ok(())
}

/// A plan: what `stlc plan --out` writes, as an object.
#[pyclass(frozen, module = "stlc")]
struct Plan {
    doc: PlanFile,
}

impl Plan {
    fn samples_of(
        &self,
        py: Python<'_>,
        pick: fn(&stlc::traj::plan_file::Track) -> &Vec<[f64; 3]>,
    ) -> PyResult<Option<Py<PyAny>>> {
        let tracks = &self.doc.agents;
        let n = tracks.first().map_or(0, |t| pick(t).len());
        if tracks.iter().all(|t| pick(t).is_empty()) {
            return Ok(None);
        }
        if tracks.iter().any(|t| pick(t).len() != n) {
            return Err(PyValueError::new_err(
                "the agents of this plan have different numbers of samples",
            ));
        }
        let mut arr = Array3::<f64>::zeros((tracks.len(), n, 3));
        for (a, t) in tracks.iter().enumerate() {
            for (k, p) in pick(t).iter().enumerate() {
                for l in 0..3 {
                    arr[[a, k, l]] = p[l];
                }
            }
        }
        Ok(Some(arr.into_pyarray(py).into_any().unbind()))
    }
}

#[pymethods]
impl Plan {
    /// Reads a plan from plan.json text (what `stlc plan --out` writes).
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<Plan> {
        match PlanFile::parse(text) {
            Ok(doc) => Ok(Plan { doc }),
            Err(e) => {
                let d = e.diagnostic(text);
                let message = rendering(std::slice::from_ref(&d), "<plan>", text);
                Err(raise::<Error>(
                    py,
                    message,
                    vec![diagnostic(&d, "<plan>", text)],
                ))
            }
        }
    }

    /// The plan as plan.json text, exactly what `stlc plan --out` writes.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.doc)
            .map(|s| s + "\n")
            .map_err(|e| Error::new_err(e.to_string()))
    }

    /// Exact robustness of the plan.
    #[getter]
    fn robustness(&self) -> Option<f64> {
        self.doc.robustness
    }
    /// Smooth robustness of the plan at `k`.
    #[getter]
    fn smooth_robustness(&self) -> Option<f64> {
        self.doc.smooth_robustness
    }
    /// Whether the plan satisfies the mission.
    #[getter]
    fn satisfied(&self) -> Option<bool> {
        self.doc.satisfied
    }
    /// Iterations run (all phases).
    #[getter]
    fn iterations(&self) -> Option<usize> {
        self.doc.iterations
    }
    /// Time to the first satisfying iterate, s (None: never satisfied).
    #[getter]
    fn t_sat(&self) -> Option<f64> {
        self.doc.t_sat_s.flatten()
    }
    /// Time of the whole solve, s.
    #[getter]
    fn t_term(&self) -> Option<f64> {
        self.doc.t_term_s
    }
    /// The agents' names.
    #[getter]
    fn agents(&self) -> Vec<String> {
        self.doc.agents.iter().map(|t| t.name.clone()).collect()
    }
    /// `"fbdl"` or `"centralized"`.
    #[getter]
    fn solver(&self) -> Option<String> {
        self.doc.solver.clone()
    }
    /// Why the last phase stopped (`"Stalled"`, `"Interrupted"`, ...).
    #[getter]
    fn stop(&self) -> Option<String> {
        self.doc.stop.clone()
    }
    /// False when planning was cut short (the progress callback returned False).
    #[getter]
    fn complete(&self) -> bool {
        self.doc.complete.unwrap_or(true)
    }
    /// The seed of the starts and restarts.
    #[getter]
    fn seed(&self) -> Option<u64> {
        self.doc.seed
    }
    /// The smoothing constant.
    #[getter]
    fn k(&self) -> Option<f64> {
        self.doc.k
    }
    /// The bound on |smooth - exact| at `k`.
    #[getter]
    fn delta(&self) -> Option<f64> {
        self.doc.delta
    }
    /// Sampling time, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.doc.dt
    }
    /// Segment length, s.
    #[getter]
    fn tau(&self) -> Option<f64> {
        self.doc.tau
    }
    /// The iteration the plan comes from.
    #[getter]
    fn best_iteration(&self) -> Option<usize> {
        self.doc.best_iteration
    }
    /// Waypoints, shape (agents, N + 1, 3) (None when the file has none).
    #[getter]
    fn waypoints(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        self.samples_of(py, |t| &t.waypoints)
    }
    /// Sampled positions, shape (agents, samples, 3).
    #[getter]
    fn positions(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        self.samples_of(py, |t| &t.p)
    }
    /// Sampled velocities, shape (agents, samples, 3) (None when the file has none).
    #[getter]
    fn velocities(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        self.samples_of(py, |t| &t.v)
    }
    /// Sampled accelerations, shape (agents, samples, 3) (None when the file has none).
    #[getter]
    fn accelerations(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        self.samples_of(py, |t| &t.a)
    }
    /// The starts, shape (agents, 3) (None when the file has none).
    #[getter]
    fn starts(&self, py: Python<'_>) -> Option<Py<PyAny>> {
        let tracks = &self.doc.agents;
        let mut arr = Array2::<f64>::zeros((tracks.len(), 3));
        for (a, t) in tracks.iter().enumerate() {
            let s = t.start?;
            for l in 0..3 {
                arr[[a, l]] = s[l];
            }
        }
        Some(arr.into_pyarray(py).into_any().unbind())
    }
    /// Every iterate: a list of dicts `iter`, `robustness`, `smooth_robustness`, `time_s`.
    #[getter]
    fn history<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.doc
            .history
            .iter()
            .map(|h| {
                let d = PyDict::new(py);
                d.set_item("iter", h.iter)?;
                d.set_item("robustness", h.robustness)?;
                d.set_item("smooth_robustness", h.smooth_robustness)?;
                d.set_item("time_s", h.time_s)?;
                Ok(d)
            })
            .collect()
    }
    /// What limits the margin: the lowest terms of the mission's conjunction on the plan,
    /// lowest first, as dicts `term`, `agents`, `robustness`, `time_s` (None when the file has
    /// none).
    #[getter]
    fn lowest<'py>(&self, py: Python<'py>) -> PyResult<Option<Vec<Bound<'py, PyDict>>>> {
        let Some(lowest) = &self.doc.lowest else {
            return Ok(None);
        };
        lowest
            .iter()
            .map(|l| {
                let d = PyDict::new(py);
                d.set_item("term", &l.term)?;
                d.set_item("agents", &l.agents)?;
                d.set_item("robustness", l.robustness)?;
                d.set_item("time_s", l.time_s)?;
                Ok(d)
            })
            .collect::<PyResult<Vec<_>>>()
            .map(Some)
    }
    /// The phases of the solve: dicts `solver`, `iterations`, `stop`, `robustness`, `time_s`.
    #[getter]
    fn phases<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.doc
            .phases
            .iter()
            .map(|p| {
                let d = PyDict::new(py);
                d.set_item("solver", &p.solver)?;
                d.set_item("iterations", p.iterations)?;
                d.set_item("stop", &p.stop)?;
                d.set_item("robustness", p.robustness)?;
                d.set_item("time_s", p.time_s)?;
                Ok(d)
            })
            .collect()
    }

    fn __repr__(&self) -> String {
        let opt = |x: Option<f64>| x.map_or("None".into(), float_repr);
        format!(
            "Plan(solver={}, agents={}, robustness={}, satisfied={}, iterations={})",
            self.doc
                .solver
                .as_ref()
                .map_or("None".into(), |s| str_repr(s)),
            self.doc.agents.len(),
            opt(self.doc.robustness),
            self.doc
                .satisfied
                .map_or("None", |s| if s { "True" } else { "False" }),
            self.doc.iterations.map_or("None".into(), |i| i.to_string())
        )
    }
}

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_function(wrap_pyfunction!(compile, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_class::<Mission>()?;
    m.add_class::<Plan>()?;
    m.add_class::<Robustness>()?;
    m.add_class::<Gradient>()?;
    m.add_class::<Conjunct>()?;
    m.add_class::<Diagnostic>()?;
    m.add("Error", py.get_type::<Error>())?;
    m.add("CompileError", py.get_type::<CompileError>())?;
    m.add("TrajectoryError", py.get_type::<TrajectoryError>())?;
    m.add("PlanError", py.get_type::<PlanError>())?;
    m.add("DEFAULT_K", stlc::ir::DEFAULT_K)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
