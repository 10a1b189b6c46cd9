//! The engine's values as the reference's Python values: an observation as the dict its
//! agents receive (same keys in the same order, numpy arrays of the same dtypes and
//! shapes, `teammate` and `enemies` as `pommer.constants.Item` members), and a step's
//! info dict with its `Result` member.

use numpy::{PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList, PyTuple};
use pyo3::{intern, Py};
use rules::{Info, Observation};

/// The members of `pommer.constants.Item` (by value) and `Result`, looked up once.
struct Enums {
    items: Vec<Py<PyAny>>,
    results: Vec<Py<PyAny>>,
}

static ENUMS: PyOnceLock<Enums> = PyOnceLock::new();

fn enums(py: Python<'_>) -> PyResult<&Enums> {
    ENUMS.get_or_try_init(py, || {
        let constants = py.import("pommer.constants")?;
        let members = |name: &str, n: u8| -> PyResult<Vec<Py<PyAny>>> {
            let class = constants.getattr(name)?;
            (0..n)
                .map(|v| class.call1((v,)).map(Bound::unbind))
                .collect()
        };
        Ok(Enums {
            items: members("Item", rules::item::ALL_ITEMS.len() as u8)?,
            results: members("Result", 4)?,
        })
    })
}

/// The `Item` member of value `id`.
fn item<'a, 'py>(py: Python<'py>, e: &'a Enums, id: u8) -> &'a Bound<'py, PyAny> {
    e.items[id as usize].bind(py)
}

/// The list of the living agents' item values, shared by one step's dicts as the
/// reference shares it.
pub fn alive_list<'py>(py: Python<'py>, obs: &Observation) -> PyResult<Bound<'py, PyList>> {
    PyList::new(py, obs.alive.iter().map(|a| a.id()))
}

/// An `n`×`n` uint8 array holding `cells` (row-major).
fn board<'py>(py: Python<'py>, n: usize, cells: &[u8]) -> PyResult<Bound<'py, PyArray2<u8>>> {
    // SAFETY: the array is new, so nothing else sees it, and every element is written
    // below before it is handed to Python.
    let array = unsafe { PyArray2::<u8>::new(py, [n, n], false) };
    unsafe { array.as_slice_mut()? }.copy_from_slice(&cells[..n * n]);
    Ok(array)
}

/// The observation's four per-cell maps as float64 arrays (the reference's `np.zeros`),
/// the cells of the bombs and flames in view written by [`Observation::scatter_maps`].
fn maps<'py>(py: Python<'py>, obs: &Observation) -> PyResult<[Bound<'py, PyArray2<f64>>; 4]> {
    let n = obs.board.size() as usize;
    let [strength, life, moving, flames] =
        std::array::from_fn(|_| PyArray2::<f64>::zeros(py, [n, n], false));
    {
        // SAFETY: the arrays are new and distinct; nothing else sees them yet.
        let (s, l, m) = unsafe {
            (
                strength.as_slice_mut()?,
                life.as_slice_mut()?,
                moving.as_slice_mut()?,
            )
        };
        let f = unsafe { flames.as_slice_mut()? };
        obs.scatter_maps(
            |i, strength, bomb_life, direction| {
                s[i] = strength.into();
                l[i] = bomb_life.into();
                m[i] = direction.into();
            },
            |i, flame_life| f[i] = flame_life.into(),
        );
    }
    Ok([strength, life, moving, flames])
}

/// The reference's observation dict of `obs`, with `alive` the step's shared list.
pub fn observation<'py>(
    py: Python<'py>,
    obs: &Observation,
    alive: &Bound<'py, PyList>,
) -> PyResult<Bound<'py, PyDict>> {
    let e = enums(py)?;
    let n = obs.board.size() as usize;
    let [strength, life, moving, flames] = maps(py, obs)?;
    let d = PyDict::new(py);
    d.set_item(intern!(py, "alive"), alive)?;
    d.set_item(intern!(py, "board"), board(py, n, obs.board.cells())?)?;
    d.set_item(intern!(py, "bomb_blast_strength"), strength)?;
    d.set_item(intern!(py, "bomb_life"), life)?;
    d.set_item(intern!(py, "bomb_moving_direction"), moving)?;
    d.set_item(intern!(py, "flame_life"), flames)?;
    d.set_item(intern!(py, "game_type"), obs.game_type.id())?;
    d.set_item(intern!(py, "game_env"), obs.game_env.as_ref())?;
    d.set_item(
        intern!(py, "position"),
        PyTuple::new(py, [obs.position.row, obs.position.col])?,
    )?;
    d.set_item(intern!(py, "blast_strength"), obs.blast_strength)?;
    d.set_item(intern!(py, "can_kick"), obs.can_kick)?;
    d.set_item(intern!(py, "teammate"), item(py, e, obs.teammate.id()))?;
    d.set_item(intern!(py, "ammo"), obs.ammo)?;
    d.set_item(
        intern!(py, "enemies"),
        PyList::new(py, obs.enemies.iter().map(|&i| item(py, e, i.id())))?,
    )?;
    d.set_item(intern!(py, "step_count"), obs.step_count)?;
    if let Some(message) = obs.message {
        // The radio game's last key: the teammate's words, a tuple as the reference's.
        d.set_item(intern!(py, "message"), PyTuple::new(py, message)?)?;
    }
    Ok(d)
}

/// The reference's info dict: `{"result": Result.X}`, with `"winners"` when won.
pub fn info<'py>(py: Python<'py>, info: &Info) -> PyResult<Bound<'py, PyDict>> {
    let e = enums(py)?;
    let d = PyDict::new(py);
    d.set_item(
        intern!(py, "result"),
        e.results[info.result as usize].bind(py),
    )?;
    if info.result == rules::GameResult::Win {
        // A list of ints (a `Vec<u8>` would become `bytes`).
        let winners: Vec<u32> = info.winners.iter().map(|&w| w.into()).collect();
        d.set_item(intern!(py, "winners"), winners)?;
    }
    Ok(d)
}
