//! A simulation of either dimension behind one type.
//!
//! The step loop is generic over `const D: usize`, which keeps the inner
//! loops free of any dimension test; callers that drive a run (recording,
//! resume, replay, analysis, a study runner) should not have to be. They hold
//! an [`AnySim`], built once from the configuration's dimension by
//! [`with_dim!`](crate::with_dim); its methods forward to the generic code.

use super::{Diagnostics, Simulation};
use crate::config::RunConfig;
use crate::error::SimError;

/// A running simulation, 2D or 3D.
pub enum AnySim {
    /// A 2D run.
    Two(Simulation<2>),
    /// A 3D run.
    Three(Simulation<3>),
}

/// `on_sim!(sim, s => expr)`: `expr` with `s` bound to the generic simulation.
#[macro_export]
#[doc(hidden)]
macro_rules! on_sim {
    ($sim:expr, $s:ident => $body:expr) => {
        match $sim {
            $crate::sim::AnySim::Two($s) => $body,
            $crate::sim::AnySim::Three($s) => $body,
        }
    };
}

impl From<Simulation<2>> for AnySim {
    fn from(s: Simulation<2>) -> Self {
        AnySim::Two(s)
    }
}

impl From<Simulation<3>> for AnySim {
    fn from(s: Simulation<3>) -> Self {
        AnySim::Three(s)
    }
}

impl AnySim {
    /// A new run from a validated configuration (see [`Simulation::new`]).
    pub fn new(cfg: &RunConfig) -> Result<Self, SimError> {
        crate::with_dim!(cfg.dim(), D => Simulation::<D>::new(cfg).map(AnySim::from))
    }

    /// One step.
    pub fn step(&mut self) -> Result<(), SimError> {
        on_sim!(self, s => s.step())
    }

    /// Advances `n` steps.
    pub fn run(&mut self, n: u64) -> Result<(), SimError> {
        on_sim!(self, s => s.run(n))
    }

    /// Whether every particle is at the current step (see
    /// [`Simulation::synchronised`]): where a run may stop or checkpoint.
    pub fn synchronised(&self) -> bool {
        on_sim!(self, s => s.synchronised())
    }

    /// What the multistep integrator did (zero for the fixed step).
    pub fn multistep_stats(&self) -> super::MultistepStats {
        on_sim!(self, s => s.multistep_stats())
    }

    /// Current step.
    pub fn step_index(&self) -> u64 {
        on_sim!(self, s => s.step_index())
    }

    /// The DEM step [s].
    pub fn dt(&self) -> f64 {
        on_sim!(self, s => s.setup.dt)
    }

    /// Particles in the box.
    pub fn particle_count(&self) -> usize {
        on_sim!(self, s => s.particle_count())
    }

    /// Diagnostics of the current step.
    pub fn diagnostics(&mut self) -> Diagnostics {
        on_sim!(self, s => s.diagnostics())
    }

    /// The state hash of the current step.
    pub fn state_hash(&mut self) -> String {
        on_sim!(self, s => s.state_hash())
    }

    /// Calls `f(species, position)` for every particle in the box, in
    /// storage order (the position as a slice of 2 or 3 coordinates).
    pub fn for_each_alive(&self, mut f: impl FnMut(u8, &[f64])) {
        on_sim!(self, s => s.for_each_alive(|sp, x| f(sp, x.as_slice())))
    }
}

/// Whether a driver's loop goes on after a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Take the next step.
    Continue,
    /// Stop here (the driver's reason is its own).
    Break,
}

impl AnySim {
    /// The one step loop of every driver (record, resume, replay,
    /// analysis): steps until step `end` and calls `after(sim)` after each
    /// step, which observes, writes, compares or samples, and may end the
    /// loop early. Returns `Break` if `after` did, `Continue` at `end`.
    pub fn advance<E: From<SimError>>(
        &mut self,
        end: u64,
        mut after: impl FnMut(&mut AnySim) -> Result<Flow, E>,
    ) -> Result<Flow, E> {
        while self.step_index() < end {
            self.step()?;
            if after(self)? == Flow::Break {
                return Ok(Flow::Break);
            }
        }
        Ok(Flow::Continue)
    }
}
