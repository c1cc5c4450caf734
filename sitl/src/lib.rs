//! windhover-sitl: a scripted fake autopilot (placeholder until its own issue).
