//! One control cycle, phase by phase, each in its own file and in this order:
//! [`sense`] (deadline, sensors, estimate), [`reference`] (now and ahead, bumpless start),
//! [`feed_forward`], [`heel_force`], [`feedback`], [`supervise`] (checks, hold watch,
//! reverse-on-load, mode transitions) and [`command`] (inner loops, drive commands).
//! [`crate::control::Controller::step`] calls them; each is an `impl` block on the controller
//! (the phases share its state, not copies of it).

pub(super) mod command;
pub(super) mod feed_forward;
pub(super) mod feedback;
pub(super) mod heel_force;
pub(super) mod reference;
pub(super) mod sense;
pub(super) mod supervise;
