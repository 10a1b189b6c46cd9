//! CPython's `random` ([`rules::pyrandom::PyRandom`], which the reference's boards need
//! too) as an [`AgentRng`]: what SimpleAgent draws from when it must decide as the
//! reference did.

use super::AgentRng;
pub use rules::pyrandom::PyRandom;

impl AgentRng for PyRandom {
    const REPLAYS_REFERENCE: bool = true;
    #[inline]
    fn random(&mut self) -> f64 {
        PyRandom::random(self)
    }

    #[inline]
    fn below(&mut self, n: usize) -> usize {
        PyRandom::below(self, n)
    }
}
