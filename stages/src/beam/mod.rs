//! The beam: the cubic B-spline Galerkin model, its modes (dense and banded
//! solvers), the Euler–Bernoulli closed forms they are checked against, and
//! the piezo pairs' forcing.

pub mod analytic;
pub mod banded;
pub mod bspline;
pub mod fem;
pub mod modal;
pub mod piezo;
pub mod subspace;
