//! windhover library.
